"""Everything Rerun: entity paths, blueprints, and logging functions that take computed data.

Recordings hold one sequence timeline ``image`` over the images shown (several splits follow each
other on it; each image's ``info`` document names its split). Entity tree::

    /                                   static AnnotationContext: every class of every category
                                        (class id 100 * category index + 1-based taxonomy id)
    /image                              the image file's bytes as on disk (EncodedImage, draw
                                        order -20: under the fills)
    /info                               per-image markdown: split, file, counts, what went wrong
    /<category>/gt/boxes                ground truth: quiet boxes, then labelled ones (FN, findings)
    /<category>/pred/boxes              evaluation: predictions (TP quiet, FP labelled with the
                                        score); every score in its details (``detail``)
    /model<k>/<category>/pred/boxes     compare: model k's layer
    /fill                               static Transform3D: fill canvas -> image pixels
    /fill/<layer path>                  the layer's fill PNG (translucent class fills, coded outlines)
    /pr/<bbox|segm>, /counts, /loss     static grids of plots (curves, bars), one entity each;
                                        /counts holds the class colours' legend beside its bars
    /legend                             static legend (codes, class colours) of the legend views
    /tables, /findings                  markdown documents

Every entity and every column costs bytes in each chunk and in the file's footer (its schema and
chunk manifest): measured, one (entity, component) column about 0.5 KB and a chunk 1 to 2 KB,
against 15 KB for a mini-preset JPEG. Hence one entity per layer, one context, optional components
sent only by entities that have them (``Frames``), and a grid of plots in one entity.

Rerun stamps every row with a time-based unique id, so two recordings of the same data differ in
those ids only: the recording id, the timeline and every logged value are fixed.

The package imports nothing itself: ``record.destination`` is read at the CLI's start-up, and
Rerun only where a recording is made. Each recording is imported from its module.
"""

"""MAD-Net and per-category Mask R-CNN on torchvision parts, and their checkpoints.

``config`` imports no torch; ``build``, ``checkpoint`` and the model modules do (import them by name).
"""

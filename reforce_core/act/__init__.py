"""The ACT reference policy (paper §3.3): a learned source of (q*, F*) chunks.

config.py (validated dataclasses), normalization.py (joints z-scored, forces
log-transformed then z-scored), model.py (context MLPs + separate motion and
force Transformer decoders), dataset.py (10 Hz anchors from control-rate
demonstrations), train.py, checkpoint.py (self-describing), ensembling.py
(temporal ensembling of overlapping chunks), runtime.py (the phase clock and
the periodic query loop shared by the node and the evaluation).
"""

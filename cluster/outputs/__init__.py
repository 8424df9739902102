"""What a run leaves behind: checkpoints (``checkpoint``), TensorBoard event files (``tb``) under the metric
names of ``tags``, videos (``video``) and reports (``report``: ``climb report``)."""

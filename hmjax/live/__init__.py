"""Text and audio in, head motion out: the streaming model and ``hmjax speak``."""

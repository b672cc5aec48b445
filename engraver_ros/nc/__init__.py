"""The NC layer: RS-274/NGC part programs -> canonical moves -> a planned tip motion."""

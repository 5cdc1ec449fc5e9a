"""GPU cell-projection renderers (HAPT, PTINT, IPTINT), one module per algorithm."""

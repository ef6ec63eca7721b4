"""Benchmarks and experiments (`scp-bench`). The only part of companion that runs the
simulation core in-process, so it imports ``sim_bridge``; nothing else in companion does."""

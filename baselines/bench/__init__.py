"""The benchmark commands (``dije-gym bench ...``), each a module that runs seeded episodes in
worker processes (``jobs``), summarises them and writes its table and figures into ``docs/``;
``demo`` is the one-minute video of the paper's story."""

"""The reader fuzz campaign (``python -m fuzz``, ``./dev fuzz``): mutated seed files, read in bounded workers.

- :mod:`fuzz.seeds`: the seed files of every format (shared data + small files derived from it).
- :mod:`fuzz.mutate`: blind and header-aimed mutations.
- :mod:`fuzz.worker`: the worker process that reads a case under a memory bound.
- :mod:`fuzz.campaign`: hands cases out, bounds their time, restarts dead workers, saves findings.
"""

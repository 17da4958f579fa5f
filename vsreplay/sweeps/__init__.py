"""Sweeps: many scenarios x seeds x trackers as content-hashed units of work, on a local
process pool or a Dask cluster, with statistics over sequences (see :mod:`.run`)."""

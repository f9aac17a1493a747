"""Imported by the pools' forkserver process only: its import is :func:`preload.warm`."""

from rastflow.runs.preload import warm

warm()

"""Imported only by multiprocessing's forkserver (as a preload module of the sweep's pools): the
forkserver dies with the process that started it. See :mod:`purevfh.study.lifeline`."""

from .lifeline import forkserver_init

forkserver_init()

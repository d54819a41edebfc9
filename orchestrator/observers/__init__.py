"""Observers of a run (libcosim's observers): they see every step; the master never writes files.

* :class:`Recorder` keeps outputs (all, or a chosen list of ``slave.output`` names) every N steps;
  :func:`write_csv` writes them as ``results.csv`` after the run, :class:`CsvStream` while it
  steps;
* :class:`VehicleLost` stops the run when the plant tilts past 90 deg, goes below the ground or
  its state stops being finite;
* :class:`Summary` computes the quadrotor's ``summary.json`` from every step
  (:func:`write_summary`), :class:`SignalSummary` that of any other system: statistics of the
  recorded outputs;
* :class:`Progress` draws the progress bar on a terminal.

Observers read the elements by their SSD names ``plant``, ``trajectory``, ``detector``
(constructor arguments) and do nothing for those that are absent. Plots are :mod:`..plots`.
"""
from .progress import Progress, ProgressBar
from .recorder import CsvStream, Recorder, write_csv
from .stop import STATE_OUTPUTS, VehicleLost
from .signals import SignalSummary
from .summary import Summary, fault_intervals, fault_of, gust_intervals, write_summary

__all__ = ["Progress", "ProgressBar", "Recorder", "CsvStream", "write_csv", "VehicleLost",
           "STATE_OUTPUTS", "Summary", "SignalSummary", "write_summary", "fault_of",
           "fault_intervals", "gust_intervals"]

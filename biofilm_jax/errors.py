"""One error vocabulary for biofilm_jax.

Every error the package raises on purpose is a `BiofilmError`; the command line
catches the base once and prints its message as one line.  Below it:

  ConfigError           a config value is unknown, lacks a unit, or is out of range
                        (also a ValueError, for callers that catch that)
  RunFileError          a run file is missing, not HDF5, not a biofilm_jax run, or
                        lacks what is asked of it (frames, a checkpoint)
  SimulationError       a run cannot go on; subclasses say why:
    NonFiniteStateError   NaN/Inf in the state (names time, cell and quantity)
    StepTooLargeError     a cell moved too far in one step, or the adaptive scheme
                          could not reach its tolerance
  ContinuumError        a continuum run failed (not finite, negative, edge at the
                        domain's end)

Inside jit, failures travel as one int32 bitmask (`Status`), as jax-md's
`PartitionError` does for neighbour lists: each step ORs its bits in, the host
reads the mask once per chunk and decides (grow a buffer and redo, or raise).
"""

from __future__ import annotations

import enum

__all__ = ["BiofilmError", "ConfigError", "RunFileError", "SimulationError", "NonFiniteStateError",
           "StepTooLargeError", "ContinuumError", "Status"]


class BiofilmError(Exception):
    """Base of every error biofilm_jax raises on purpose (one line, for the CLI)."""


class ConfigError(BiofilmError, ValueError):
    """A configuration value is unknown, lacks a unit, or is out of range."""


class RunFileError(BiofilmError, ValueError):
    """A run file is missing, unreadable, not a biofilm_jax run, or lacks what is asked."""


class SimulationError(BiofilmError):
    """A run cannot go on; the message says when, where and what to change."""


class NonFiniteStateError(SimulationError, FloatingPointError):
    """A NaN or Inf appeared in the state; the message names time, cell and quantity."""


class StepTooLargeError(SimulationError, FloatingPointError):
    """A cell moved more than the step-size guard allows in one step (or the adaptive
    scheme could not reach its tolerance): dt is too large to be trusted."""


class ContinuumError(BiofilmError, RuntimeError):
    """A continuum (two-fluid model) run failed: not finite, negative, or out of its domain."""


class Status(enum.IntFlag):
    """Bits of the in-jit status word of a chunk (int32; 0 = all well).

    The first four are buffer overflows — the host grows that buffer and redoes
    the chunk, so nothing is dropped; the others are failures the host raises.
    """

    OK = 0
    CELL_SLOTS = 1        # a division found no free slot
    EVENT_BUFFER = 2      # more divisions/removals than the event buffers hold
    NEIGHBOR_LIST = 4     # the jax-md list overflowed (cells per bin or pairs)
    CONTACT_LIST = 8      # the contact list overflowed
    SUBSTEPS = 16         # "adaptive": a step hit max_substeps before reaching tol
    NON_FINITE = 32       # NaN/Inf in a live cell
    TOO_FAR = 64          # a cell moved more than the step-size guard (colony.MAX_MOVE·R) in one step
    BUFFERS = CELL_SLOTS | EVENT_BUFFER | NEIGHBOR_LIST | CONTACT_LIST

"""The bag errors, one module for every reader and writer of bags.

:class:`BagError` for a bag that cannot be written or read,
:class:`BagExistsError` when the output exists and ``force`` was not given,
:class:`BagReadError` for a missing or corrupt bag or a topic/joint not in it.
``clutch_twin.bag.writer`` and ``clutch_twin.bag.reader`` re-export them.
"""
from __future__ import annotations


class BagError(Exception):
    """A bag cannot be written (or read): the message names the path and the reason."""


class BagExistsError(BagError):
    """The output bag exists already and ``force`` was not given."""


class BagReadError(BagError):
    """A bag is missing or corrupt, or a requested topic/joint is not in it."""

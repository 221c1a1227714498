"""The one exception the command line reports as a user's mistake (kept free of heavy
imports, so that the command line can catch it before torch is loaded)."""

from __future__ import annotations

__all__ = ["UserError", "one_line"]


class UserError(ValueError):
    """A mistake in what was asked for (unknown hyperparameter or env kwarg, a seed outside its
    range, a run folder that exists or does not, a corrupt run file). The message names the
    culprit and what is accepted; the command line prints it on one line and exits with
    status 2."""


def one_line(e: BaseException) -> str:
    """``e``'s message on one line of at most 300 characters, for a :class:`UserError` that
    quotes a library's (often multi-line) complaint."""
    return " ".join(str(e).split())[:300]

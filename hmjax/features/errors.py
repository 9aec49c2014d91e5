"""Bad input: re-exports of :mod:`hmjax.errors` (the formats below features use them too)."""

from hmjax.errors import BadInputError, Exclusion, exclusion_from_error, reason_category

__all__ = ["BadInputError", "Exclusion", "exclusion_from_error", "reason_category"]

"""A cohort's references as tasks: one trial's reference summary, or why it has none."""

from __future__ import annotations

from ioc.errors import IocError


def reference_summary(subject_id: str, trial: str, use_cache: bool = True, events: str = "auto") -> dict:
    """One trial's reference summary (built, or read from the cache), or {subject, trial, error} for bad data."""
    from ioc.mocap.pipeline import build_reference
    from ioc.mocap.reference import ReferenceOptions

    try:
        return build_reference(subject_id, trial, ReferenceOptions(events=events), use_cache=use_cache).summary()
    except IocError as exc:  # bad data of one trial: reported, the others go on
        return {"subject": subject_id, "trial": trial, "error": str(exc)}

"""User-facing errors of the toolkit; the CLI turns any IocError into a clean message."""


class IocError(Exception):
    """Base class of every error the toolkit reports to the user."""


class UnknownSubjectError(IocError):
    """A subject id that is not in participants.csv."""


class UnknownTrialError(IocError):
    """A trial name other than static, normal or fast."""


class DataFileError(IocError):
    """A data file of the repository is missing or unreadable."""

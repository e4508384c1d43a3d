"""Which exceptions the CLI reports as bad input (one line, exit status 2)."""

from __future__ import annotations


def user_error_types() -> tuple[type[BaseException], ...]:
    """The error types of every layer that mean "bad input", imported lazily."""
    from badminton_twin.twin.errors import TwinError

    types: list[type[BaseException]] = [TwinError]
    try:
        from badminton_twin.control.errors import ControlError

        types.append(ControlError)
    except ImportError:  # pragma: no cover - the package is always installed
        pass
    try:
        from badminton_twin.learn.errors import LearnError

        types.append(LearnError)
    except ImportError:  # pragma: no cover
        pass
    from badminton_twin.study.errors import StudyError

    types.append(StudyError)
    from badminton_twin.atomic import JsonFileError
    from badminton_twin.outputs import OutputError

    types += [OutputError, JsonFileError]
    return tuple(types)

"""Range checks every config section shares, so that a key out of range is one line naming
it, in the same words for a built-in section and one of yours.

A leaf: it imports nothing of explab's but its errors, so that a component's config class
imports it at module level, and the config's other modules and the components all stand on it.
"""

from __future__ import annotations

import math

from explab.errors import ConfigError

Number = float | int


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    def num(x: float) -> str:
        return str(x) if isinstance(x, int) else f"{x:g}"

    if high is None:
        if low == 0 and low_open:
            return "be positive (> 0)"
        return f"be {'>' if low_open else '>='} {num(low)}"  # type: ignore[arg-type]
    if low is None:
        return f"be {'<' if high_open else '<='} {num(high)}"
    return f"lie in {'(' if low_open else '['}{num(low)}, {num(high)}{')' if high_open else ']'}"


def check_range(values: dict[str, Number | list[Number] | None], low: float | None = None,
                high: float | None = None, *, low_open: bool = False, high_open: bool = False,
                hint: str = "", kind: str = "config key") -> None:
    """One line naming the first key outside ``low``..``high`` and the range it must lie in,
    so that every section (a component of your own included) reports bad values alike, before
    a library deep inside raises. Bounds are inclusive unless ``low_open``/``high_open``;
    ``None`` (unset) passes, NaN never does; a list value is checked element by element
    (layer sizes). ``hint`` is appended: what the bounds mean, or the fix. ``kind`` names what
    the keys are (the CLI's ``option`` for its own arguments)."""
    for key, value in values.items():
        if value is None:
            continue
        for v in value if isinstance(value, list) else [value]:
            ok = not math.isnan(v)
            if low is not None:
                ok = ok and (v > low if low_open else v >= low)
            if high is not None:
                ok = ok and (v < high if high_open else v <= high)
            if not ok:
                what = f"every entry of {kind} '{key}'" if isinstance(value, list) else f"{kind} '{key}'"
                raise ConfigError(f"{what} must {_range_text(low, high, low_open, high_open)}, got "
                                  f"{value}{f' ({hint})' if hint else ''}")


def check_positive(values: dict[str, Number | list[Number] | None]) -> None:
    """One line per key that must be positive; ``None`` means unset and passes."""
    check_range(values, 0, low_open=True)


def check_unit(values: dict[str, Number | None], hint: str = "") -> None:
    """Discounts, lambdas, fractions and loss weights: each must lie in [0, 1]."""
    check_range(values, 0, 1, hint=hint)



def check_device(device: str) -> None:
    import torch

    kind = device.split(":", 1)[0]
    if kind not in ("cpu", "cuda"):
        raise ConfigError(f"config key 'device': '{device}' is not a device. Use cpu, cuda or cuda:N")
    if kind == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"config key 'device': {device} was asked for, but torch sees no CUDA GPU here "
            f"(torch {torch.__version__}). Use device=cpu, or a machine and torch build with CUDA"
        )

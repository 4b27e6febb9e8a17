"""The wording of scenario problems: :class:`ScenarioError`, pydantic's errors turned into one
line each (:func:`format_validation_error`), and how numbers and vectors are printed in them."""

from __future__ import annotations

import math
import re

import numpy as np
from pydantic import ValidationError


class ScenarioError(ValueError):
    """A scenario that breaks one or more rules; ``problems`` lists each as one line (the same
    problem of several list items folded into one, :func:`fold_repeats`)."""

    def __init__(self, problems: list[str], source: str | None = None):
        self.problems = fold_repeats(problems)
        self.source = source
        head = f"{source}: " if source else ""
        n = len(self.problems)
        super().__init__(f"{head}{n} problem{'s' if n != 1 else ''} in scenario:\n  " + "\n  ".join(self.problems))


def _loc(parts) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p in ("rectangle", "disc", "str", "float", "int", "list[...]", "tuple[...]"):
            continue  # pydantic's union branch labels: noise for the reader
        elif str(p).startswith(("list[", "tuple[", "literal[", "function-", "tagged-union[")):
            continue
        else:
            out += f".{p}" if out else str(p)
    return out


# pydantic error types -> our one message format: "<location> <rule>, got <value>".
_MESSAGES = {
    "greater_than_equal": "{loc} must be >= {ge}, got {got}",
    "greater_than": "{loc} must be > {gt}, got {got}",
    "less_than_equal": "{loc} must be <= {le}, got {got}",
    "less_than": "{loc} must be < {lt}, got {got}",
    "extra_forbidden": "{loc} is not a known key",
    "missing": "{loc} is required but missing",
    "too_short": "{loc} must have at least {min_length} entries, got {got}",
    "too_long": "{loc} must have at most {max_length} entries, got {actual_length}",
    "string_pattern_mismatch": "{loc} must be a name of letters, digits and _ (not starting with a digit), got {got}",
    "literal_error": "{loc} must be one of {expected}, got {got}",
    "union_tag_invalid": "{loc}.shape must be 'rectangle' or 'disc', got {tag!r}",
    "union_tag_not_found": "{loc} needs a shape ('rectangle' or 'disc')",
    "finite_number": "{loc} must be a finite number, got {got}",
    "int_from_float": "{loc} must be a whole number, got {got}",
    "int_parsing_size": "{loc} must be a whole number of at most 18 digits, got {got}",
    "string_too_long": "{loc} must have at most {max_length} characters, got {length}",
}

_BOUNDS = ("greater_than_equal", "greater_than", "less_than_equal", "less_than")

# "wrong type" errors: what each says the value must be. A field with several allowed types
# (a number or an expression) reports one such error per type; they are merged into one line.
_TYPES = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a table",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
}


def _got(value) -> str:
    """The offending value in a message: plain numbers, short text (one line)."""
    if isinstance(value, (np.floating, np.integer)) and not isinstance(value, np.bool_):
        value = value.item()
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _num(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else repr(value)


def format_validation_error(exc: ValidationError) -> list[str]:
    problems: list[str] = []
    seen: set[str] = set()
    errors = exc.errors(include_url=False)
    # A field that may be "one item or a list" reports a failure for both forms: keep the
    # item's, which says what is wrong, and drop "should be a valid list".
    item_locs = {_loc(e["loc"]) for e in errors if e["type"] != "list_type"}
    specific = {_loc(e["loc"]) for e in errors if e["type"] not in _TYPES}
    wanted: dict[str, list[str]] = {}
    for err in errors:
        loc = _loc(err["loc"])
        if err["type"] == "list_type" and any(other.startswith(loc) for other in item_locs):
            continue
        if err["type"] in _TYPES:
            if loc not in specific:  # else another branch of the union says what is wrong
                wanted.setdefault(loc, [])
                if _TYPES[err["type"]] not in wanted[loc]:
                    wanted[loc].append(_TYPES[err["type"]])
                    if len(wanted[loc]) == 1:
                        problems.append((loc, err.get("input")))
            continue
        got = err.get("input")
        fields = {k: _num(v) if isinstance(v, (int, float)) else v for k, v in err.get("ctx", {}).items()}
        template = _MESSAGES.get(err["type"])
        if err["type"] in ("too_short", "too_long") and fields.get("max_length") == "3":
            template = "{loc} must have between 1 and 3 entries (one per axis), got {got}"
        if template is not None:
            msg = template.format(loc=loc, got=_got(got), length=len(got) if isinstance(got, str) else "?", **fields)
            if isinstance(got, float) and not math.isfinite(got) and err["type"] in _BOUNDS:
                msg = msg.replace(" must be ", " must be a finite number ", 1)  # nan fails the bound first
        elif err["type"] == "value_error":
            msg = f"{loc} {err['msg'].removeprefix('Value error, ')}"
        else:
            msg = f"{loc}: {err['msg'].lower()}" + (f", got {_got(got)}" if not isinstance(got, dict) else "")
        if msg not in seen:
            seen.add(msg)
            problems.append(msg)
    out = []
    for item in problems:
        if isinstance(item, tuple):
            loc, got = item
            item = f"{loc} must be {' or '.join(wanted[loc])}, got {_got(got)}"
        out.append(item)
    return out


def _fmt(value) -> str:
    """A number as Python prints it (``50.0``, ``0.1``, ``inf``), never ``np.float64(50.0)``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return repr(value)
    return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))


def _vec(values) -> str:
    return "[" + ", ".join(_fmt(v) for v in values) + "]"


def _dimension_problem(where: str, vector, dim: int) -> str | None:
    if len(vector) != dim:
        return f"{where} must have {dim} component(s) (the domain is {dim}-D), got {len(vector)}"
    return None


# "reactions[3] (A + B -> C): rest" or "task B0: rest" -> the field, the item, an optional label, the rest
_ITEM = re.compile(r"^(?P<field>[A-Za-z_][\w.]*)\[(?P<index>\d+)\](?P<label> \([^()]*\))?(?P<rest>[:;,]? .*)$")
_NAMED = re.compile(r"^(?P<field>task|motion|species) (?P<index>[A-Za-z_]\w*)(?P<label>)(?P<rest>: .*)$")


def _ranges(indices: list[int]) -> str:
    """``[1, 2, 3, 5]`` as ``"1-3, 5"``."""
    runs: list[list[int]] = []
    for i in indices:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs)


def fold_repeats(problems: list[str]) -> list[str]:
    """One line for a problem that several items of a list share word for word after their
    location: ``reactions[0] (A + U1 -> B): c_d dt > 1`` and the same for ``reactions[1..15]``
    become ``reactions[0] (A + U1 -> B) and 15 more (reactions 1-15): c_d dt > 1``, and
    ``task B0: ...`` to ``task B3: ...`` become ``task B0 and 3 more (B1, B2, B3): ...``, at the
    first one's place; every other line is kept as it is, in order."""
    groups: dict[tuple[str, str], list[int]] = {}
    parsed = []
    for n, line in enumerate(problems):
        m = _ITEM.match(line) or _NAMED.match(line)
        parsed.append(m)
        if m is not None:
            groups.setdefault((m["field"], m["rest"]), []).append(n)
    out = []
    for n, line in enumerate(problems):
        m = parsed[n]
        members = groups.get((m["field"], m["rest"])) if m is not None else None
        if not members or len(members) == 1:
            out.append(line)
        elif members[0] == n:
            others = [parsed[k]["index"] for k in members[1:]]
            if m.re is _ITEM:
                head = f"{m['field']}[{m['index']}]{m['label'] or ''}"
                which = f"{m['field']} {_ranges([int(i) for i in others])}"
            else:
                head, which = f"{m['field']} {m['index']}", ", ".join(others)
            out.append(f"{head} and {len(others)} more ({which}){m['rest']}")
    return out

"""What text may enter a generated file: identifiers checked, free text flattened, the rest refused.

Every value a template interpolates passes :func:`interpolated` (the Jinja2 environment's
``finalize``): a string that could end a comment, start a line of its own (a Makefile
rule, a preprocessor directive) or carry a control character is refused with a
CodegenError, unless the generator built it as :class:`Verbatim` text (the preambles).
Free text from a model (units, descriptions, set names, the regenerate command with its
paths) goes through :func:`comment_text` first, so it arrives flattened; identifiers go
through :func:`check_identifier`.
"""

from __future__ import annotations

import re

from underact.derive.errors import CodegenError, ModelError

C_KEYWORDS = frozenset(
    [
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
        "_Alignas",
        "_Alignof",
        "_Atomic",
        "_Bool",
        "_Complex",
        "_Generic",
        "_Imaginary",
        "_Noreturn",
        "_Static_assert",
        "_Thread_local",
        "asm",
        "typeof",
        "bool",
        "true",
        "false",
        "NULL",
        "main",
    ]
)
RESERVED_PREFIXES = ("casadi", "__")  # CasADi's runtime names its helpers casadi_*; __ is the implementation's
IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
MAX_IDENTIFIER = 64  # characters of a model's C prefix (file names add at most 20)


class Verbatim(str):
    """Text the generator composed itself (a comment block it closed): interpolated as it is."""


def comment_text(text: str) -> str:
    """``text`` made safe inside a C block comment or a ``#`` line: no ``*/``, ``/*``, line breaks or controls."""
    flat = "".join(ch if ch.isprintable() else " " for ch in text)
    return flat.replace("*/", "* /").replace("/*", "/ *").replace("\\", "/")


def check_identifier(name: str, what: str, field: str = "name") -> str:
    """``name`` if it can prefix or name C symbols; else a ModelError naming the rule it breaks."""
    low = name.lower()
    if not IDENTIFIER.match(name):
        raise ModelError(
            f"{what} must be an ASCII identifier (it names C symbols and files)",
            field=field,
            value=name,
            hint="letters, digits and _, starting with a letter",
        )
    if "__" in name or name.endswith("_"):
        tidy = re.sub(r"_+", "_", name).rstrip("_") or "model"
        raise ModelError(
            f"{what} has a double or trailing underscore, which CasADi refuses in the C function names it prefixes",
            field=field,
            value=name,
            hint=f"single underscores between words, none at the end (e.g. {tidy!r})",
        )
    if len(name) > MAX_IDENTIFIER:
        raise ModelError(
            f"{what} is {len(name)} characters long; at most {MAX_IDENTIFIER}", field=field, value=name[:40] + "…"
        )
    if name in C_KEYWORDS or any(low.startswith(p) for p in RESERVED_PREFIXES):
        raise ModelError(
            f"{what} is a C keyword or a name CasADi's generated code uses",
            field=field,
            value=name,
            hint="choose another name (e.g. add a suffix); casadi_* and C keywords are taken",
        )
    return name


def interpolated(value: object) -> object:
    """Jinja2 ``finalize``: pass numbers, identifiers and plain text; refuse what could escape its context."""
    if isinstance(value, Verbatim) or not isinstance(value, str):
        return value
    bad = next((ch for ch in value if not ch.isprintable()), None)
    if bad is not None or "*/" in value or "/*" in value or "\\" in value:
        shown = value if len(value) <= 60 else value[:60] + "…"
        why = f"control character {bad!r}" if bad is not None else "a comment delimiter or backslash"
        raise CodegenError(f"refused to write {shown!r} into a generated file: it holds {why}")
    return value

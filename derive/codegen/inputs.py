"""CasADi's input tests moved to each kernel's entry, so that its arithmetic is one straight line.

CasADi's calling convention lets a caller pass NULL for an input, meaning zeros, and its SX kernels test the
pointer at every read (``a4=arg[0]? arg[0][1] : 0;``). Those tests split a kernel into basic blocks, and gcc
then keeps the ``sin`` and ``cos`` of one angle as two libm calls instead of one ``sincos`` (the Pendubot's
forward dynamics: 16.7 → 14.7 ns with one test per input, README, issue 14). :func:`hoist_input_tests` keeps
the convention and tests each input once, where the kernel starts: ``in0 = arg[0] ? arg[0] : zeros`` with a
static array of zeros (no allocation; as long as the longest input read), then reads ``in0[1]``.
"""

from __future__ import annotations

import re

_KERNEL = re.compile(
    r"^static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, "
    r"int mem\) \{\n",
    re.M,
)
_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_DECLARATION = re.compile(r"  casadi_(?:real|int) [^;\n]*;\n")
ZEROS = "casadi_zero_input"


def hoist_input_tests(text: str) -> str:
    """``text`` (CasADi's C) with every SX kernel's per-read input tests replaced by one test per input at its
    entry; kernels without such reads, and everything outside kernels, unchanged. Same results for every call,
    NULL inputs included."""
    pieces: list[str] = []
    longest = 0
    pos = 0
    first_kernel: int | None = None
    for start in _KERNEL.finditer(text):
        end = text.find("\n}\n", start.end())
        if end < 0:
            break
        body = text[start.end() : end + 1]
        reads = [(int(m.group(1)), int(m.group(2))) for m in _READ.finditer(body)]
        if not reads:
            continue
        if first_kernel is None:  # before the kernel and the comment line that names it
            line = text.rfind("\n", 0, start.start() - 1) + 1
            at = line if text.startswith("/*", line) else start.start()
            first_kernel = len("".join(pieces)) + (at - pos)
        longest = max(longest, *(j + 1 for _, j in reads))
        inputs = sorted({i for i, _ in reads})
        body = _READ.sub(lambda m: f"in{m.group(1)}[{m.group(2)}]", body)
        declared = 0
        while (d := _DECLARATION.match(body, declared)) is not None:
            declared = d.end()
        hoisted = "".join(f"  const casadi_real *in{i} = arg[{i}] ? arg[{i}] : {ZEROS};\n" for i in inputs)
        pieces.append(text[pos : start.end()] + body[:declared] + hoisted + body[declared:])
        pos = end + 1
    if first_kernel is None:
        return text
    out = "".join(pieces) + text[pos:]
    zeros = f"static const casadi_real {ZEROS}[{longest}] = {{0}};\n\n"
    return out[:first_kernel] + zeros + out[first_kernel:]

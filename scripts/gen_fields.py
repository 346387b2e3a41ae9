"""Write each core-described class's fields for type checkers (the `if TYPE_CHECKING:`
block in its body) from the core's definition: run after changing a model's parameters in
`crates/hauv_core` and rebuilding. tests/test_described.py fails until it has been run.

    python scripts/gen_fields.py
"""

import inspect
import sys
from pathlib import Path

import hauv
from hauv.model._described import FIELDS_BEGIN, FIELDS_END, field_block

CLASSES = (hauv.SlidingMode, hauv.PD, hauv.SuperTwisting, hauv.Current, hauv.Thruster, hauv.VehicleParams)


def write(cls) -> bool:
    """Writes cls's block into its source file; whether the file changed."""
    path = Path(inspect.getsourcefile(cls))
    text = path.read_text()
    head = f"class {cls.__name__}("
    at = text.index(head)
    body = text.index(":\n", at) + 2
    doc_end = text.index('"""', text.index('"""', body) + 3) + 4 if text[body:].lstrip().startswith('"""') else body
    block = field_block(cls._info) + "\n"
    if text.find(FIELDS_BEGIN, at) == doc_end:
        end = text.index(FIELDS_END, doc_end) + len(FIELDS_END) + 1
        new = text[:doc_end] + block + text[end:]
    else:
        new = text[:doc_end] + block + ("\n" if text[doc_end:doc_end + 1] != "\n" else "") + text[doc_end:]
    if new != text:
        path.write_text(new)
    return new != text


if __name__ == "__main__":
    changed = [c.__name__ for c in CLASSES if write(c)]
    print("rewrote the fields of " + ", ".join(changed) if changed else "every class's fields were up to date")
    sys.exit(0)

"""The compiled kernels, or None without them: the mechanism's (src/umac_ctrl/_dynamics.c),
one IFTSTSMC step's (src/umac_ctrl/_iftstsmc.c) and the cycle's PMAC text: the emulator's
number printing and line cutting, the loop's reading of a reply (src/umac_ctrl/_pmactext.c).

setup.py builds them where the install has a C compiler; where it has none, the install
still succeeds and every caller runs the Python kernels, which give the same bits (the same
text), slower.
"""

from __future__ import annotations

from types import ModuleType

kernels: ModuleType | None
try:
    from umac_ctrl import _dynamics as kernels
except ImportError:
    kernels = None

law_kernels: ModuleType | None
try:
    from umac_ctrl import _iftstsmc as law_kernels
except ImportError:
    law_kernels = None

text_kernels: ModuleType | None
try:
    from umac_ctrl import _pmactext as text_kernels
except ImportError:
    text_kernels = None

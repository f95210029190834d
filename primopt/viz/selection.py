"""Which items of a file to show: selection strings such as ``0-9,15`` and their checks.

The selections are the files' own (:mod:`primopt.files`, where every command takes them
from); this module keeps their names where the viewer's modules import them.
May use: :mod:`primopt.files`.
"""

from primopt.files import check_indices, parse_selection, ranges

__all__ = ["check_indices", "parse_selection", "ranges"]

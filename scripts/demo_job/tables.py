# SPDX-License-Identifier: GPL-3.0-or-later
"""Markdown tables for the demo's printed and written reports."""


def yes(flag):
    return "yes" if flag else "NO"


def markdown(table):
    """A list of rows (the first is the header) as a Markdown table with aligned columns."""
    cells = [[str(c) for c in row] for row in table]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cells[0]))]

    def line(row):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule] + [line(r) for r in cells[1:]])

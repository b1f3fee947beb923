# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive tools (WorkSpaceTools and the operators they drive): the Enhance sculpt brush."""

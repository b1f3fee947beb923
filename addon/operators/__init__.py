# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per tool; each defines its Operator classes and ``register``/``unregister``."""

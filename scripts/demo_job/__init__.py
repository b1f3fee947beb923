# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's sections, run by ``scripts/main_job.py`` inside Blender with the extension installed.

A section is a function ``section_x(job) -> [written paths]`` in the module of its tool; it
records whether its checks passed as ``job.manifest["x_ok"]`` (the demo exits non-zero when one
is False). ``job`` gives ``job.bpy``, ``job.tqlbo`` (the copy the extension shipped),
``job.addon("core.mesh_io")`` (modules of the *installed* add-on), ``job.load_model(name)``
(an empty scene with one model imported), ``job.model_files`` and ``job.out_dir``.

Modules: ``operators`` (every Laplacian kind on every model, Check Mesh), ``skeleton``,
``brush``, ``smooth`` (noisy scan, Enhance family, mixed mesh), ``deform``; every section renders
through ``render`` and writes tables with ``tables``.
"""

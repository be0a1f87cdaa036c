"""Sphinx configuration of linegraph's API reference (``bash scripts/build_api_docs.sh``).

The pages document the modules from their docstrings (autodoc; napoleon reads their
``Args:`` / ``Returns:`` sections). The build runs nitpicky with warnings as errors, so every
cross-reference to a linegraph object must resolve; references to other libraries' objects
cannot (the build has no network for intersphinx) and are the only ones ignored.
"""

import dataclasses
import importlib
import os
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, ROOT)

from sphinx.ext.napoleon import Config as NapoleonConfig  # noqa: E402
from sphinx.ext.napoleon.docstring import GoogleDocstring  # noqa: E402

import linegraph  # noqa: E402

project = "linegraph"
release = version = linegraph.__version__
copyright = "linegraph authors"

extensions = ["sphinx.ext.autodoc"]
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path = []

# rospy and roslib come from a ROS install (Debian's python3), not from the venv; the one
# module that imports them does so inside a function, and the docs never need them
autodoc_mock_imports = ["rospy", "roslib", "rosgraph"]
autodoc_member_order = "bysource"
# defaults as the source writes them (``VehicleConfig()``), not as the repr of a whole config
autodoc_preserve_defaults = True
autodoc_default_options = {"show-inheritance": True}

nitpicky = True
# other libraries' types in signatures (numpy, gtsam, pathlib, ...) have no inventory offline
nitpick_ignore_regex = [
    (r"py:.*", r"(?!linegraph\.).+\..+"),
    # the layers above the library (commands, experiments, benchmarks, studies, the simulator,
    # the mappers and the marina job) are not part of this reference; docstrings still name them
    (r"py:.*", r"linegraph\.(apps\.(cli|commandline|jobs|experiments|bench|studies)"
                r"|sources\.(sim|marina|data)|estimation\.mapping)(\..+)?"),
    # private helpers (a leading underscore) are named in docstrings but have no page
    (r"py:.*", r"(.+\.)?_[A-Za-z][^.]*(\..+)?"),
]
nitpick_ignore = [("py:mod", "tomllib")]


# napoleon reads a one-line attribute docstring ``X: Y`` as "of type X", but the ``#:`` comments
# of the configs say ``unit, reason`` or ``unit: reason`` (``#: deg: the PTU's step``), so
# attribute and data docstrings are left as they are; every other docstring's ``Args:`` /
# ``Returns:`` sections go through napoleon's Google reader.
NAPOLEON = NapoleonConfig(napoleon_google_docstring=True, napoleon_numpy_docstring=False, napoleon_use_rtype=False)


def _google_sections(app, what, name, obj, options, lines):
    if what in ("attribute", "data", "property"):
        return
    lines[:] = GoogleDocstring(lines, NAPOLEON, app, what, name, obj, options).lines()


def _factory_defaults(app, what, name, obj, options, signature, return_annotation):
    """A dataclass's signature with ``TopicsConfig()`` where inspect writes ``<factory>``: the
    Python domain parses a signature as Python, and ``<factory>`` is not."""
    if signature is None or "<factory>" not in signature or not dataclasses.is_dataclass(obj):
        return None
    for field in dataclasses.fields(obj):
        if field.default_factory is not dataclasses.MISSING and field.init:
            made = getattr(field.default_factory, "__name__", "")
            shown = f"{made}()" if made.isidentifier() else "..."
            signature = signature.replace("= <factory>", f"= {shown}", 1)
    return signature, return_annotation


def _real_name(dotted: str):
    """``module.qualname`` where the object named ``dotted`` is defined, or None: a package's
    docstring names what it re-exports (``linegraph.apps.pipeline.run``), the pages document it
    where it lives (``linegraph.estimation.loop.run``)."""
    parts = dotted.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if module and qualname:
            return f"{module}.{qualname}"
        return None
    return None


def _follow_reexport(app, env, node, contnode):
    """Resolve a reference to a re-exported name at the object's own module."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    if not target.startswith("linegraph"):
        modname = node.get("py:module") or ""
        classname = node.get("py:class")
        scopes = [f"{modname}.{classname}", modname] if classname else [modname]
        candidates = [f"{scope}.{target.lstrip('.')}" for scope in scopes if scope]
    else:
        candidates = [target]
    domain = env.get_domain("py")
    for dotted in candidates:
        real = _real_name(dotted)
        if real and real != dotted:
            node = node.deepcopy()
            node["reftarget"] = real
            found = domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], real, node, contnode)
            if found is not None:
                return found
    return None


def setup(app):
    app.connect("autodoc-process-docstring", _google_sections)
    app.connect("autodoc-process-signature", _factory_defaults)
    app.connect("missing-reference", _follow_reexport)

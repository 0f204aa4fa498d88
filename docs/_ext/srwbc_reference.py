r"""The site's generated references: read at build time from the code, never copied into a page.

Directives (used from the Markdown pages as ```` ```{srwbc-cli} ```` fences):

- ``srwbc-cli``: every command of ``srwbc_viz.cli.build_parser()`` with its usage, help and arguments.
- ``srwbc-config``: the controller file's keys from the parameter schema
  (``srwbc_viz.control.params.CONTROLLER_PARAMETERS``, ``TASK_PARAMETERS``), their defaults from
  ``ControllerParams`` and ``TaskSpec``, their meanings from those classes' docstrings, and each registered
  task kind's own keys (``Task.options``).
- ``srwbc-file-keys robot`` / ``scenario``: the robot file's and the scenario file's keys from the schema their
  loaders read them through (``srwbc_viz.robot.keys``, ``srwbc_viz.scenario.keys``; ``srwbc_viz.schema``).
- ``srwbc-api``: every name of ``srwbc_viz.control.__all__`` through autodoc, grouped by the module that
  defines it; a name without a docstring is a build warning (an error under ``-W``).
- ``srwbc-examples``: every ``examples/*.py`` of the repository with its module docstring and its code.

References written against a defining module (``srwbc_viz.control.tasks.base.TaskSpec``) resolve to the
name the package exports (``srwbc_viz.control.TaskSpec``), where the API page documents it.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import inspect
import os
import re
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

REPO = Path(__file__).resolve().parents[2]
LOG = logging.getLogger(__name__)


def _parse(directive: SphinxDirective, rst: list[str]) -> list[nodes.Node]:
    node = nodes.section() if any(line.startswith("---") or line.startswith("~~~") for line in rst) else nodes.Element()
    node.document = directive.state.document
    nested_parse_with_titles(directive.state, StringList(rst, source="(generated)"), node)
    return node.children


def _escape(text: str) -> str:
    """Plain text as RST inline text (markup characters taken literally)."""
    return re.sub(r"([\\`*_|])", r"\\\1", text)


def _literal(text: str) -> str:
    return f"``{text}``" if text else ""


def _table(header: list[str], rows: list[list[str]], widths: str = "auto") -> list[str]:
    out = [".. list-table::", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in [header, *rows]:
        first = True
        for cell in row:
            out.append(f"   {'* -' if first else '  -'} {cell if cell else ' '}")
            first = False
    return [*out, ""]


def _heading(title: str, char: str) -> list[str]:
    return [title, char * max(len(title), 3), ""]


# -- the command line ---------------------------------------------------------------------------------------


def _argument_rows(parser: argparse.ArgumentParser) -> list[list[str]]:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if action.option_strings:
            names = ", ".join(action.option_strings)
            if action.nargs != 0:
                names += " " + (action.metavar or action.dest.upper())
        else:
            names = action.metavar or action.dest
        help_text = (action.help or "") % {"default": action.default, "prog": parser.prog} if action.help else ""
        extra = []
        if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
            extra.append("choices: " + ", ".join(map(str, action.choices)))
        if action.required and action.option_strings:
            extra.append("required")
        if action.default not in (None, False, argparse.SUPPRESS) and "default" not in help_text:
            extra.append(f"default: {action.default}")
        text = _escape(help_text) + (f" ({'; '.join(map(_escape, extra))})" if extra else "")
        rows.append([_literal(names), text])
    return rows


def _usage(parser: argparse.ArgumentParser) -> list[str]:
    """The parser's usage line as ``--help`` prints it, wrapped at 100 columns (the page's width)."""
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        usage = parser.format_usage().strip()
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved
    return [".. code-block:: text", "", *("   " + line for line in usage.splitlines()), ""]


class CliDirective(SphinxDirective):
    """Every sub-command of ``srwbc-viz``, from the parser ``srwbc-viz`` itself uses."""

    def run(self):
        cli = importlib.import_module("srwbc_viz.cli")
        self.env.note_dependency(cli.__file__)
        parser = cli.build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        helps = {choice.dest: choice.help for choice in sub._choices_actions}
        rst = _usage(parser)
        for name, command in sub.choices.items():
            rst += _heading(f"srwbc-viz {name}", "-")
            rst += [_escape(helps.get(name) or command.description or ""), ""]
            rst += _usage(command)
            rows = _argument_rows(command)
            if rows:
                rst += _table(["argument", "meaning"], rows, "30 70")
        return _parse(self, rst)


# -- the configuration ---------------------------------------------------------------------------------------


def _attribute_docs(cls) -> dict[str, str]:
    """The ``Attributes:`` entries of a Google-style class docstring, by name (continuation lines joined)."""
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    inside, current, indent = False, None, None
    for line in doc.splitlines():
        if re.match(r"^(Attributes|Args):\s*$", line):
            inside, current, indent = True, None, None
            continue
        if not inside:
            continue
        if line and not line.startswith(" "):
            inside = False
            continue
        match = re.match(r"^(\s+)(\w+): (.*)$", line)
        if match and (indent is None or len(match.group(1)) == indent):
            indent = len(match.group(1))
            current = match.group(2)
            out[current] = match.group(3).strip()
        elif current and line.strip():
            out[current] += " " + line.strip()
    return out


def _default(field: dataclasses.Field) -> str:
    if field.default is not dataclasses.MISSING:
        return _literal(repr(field.default).replace("'", '"').replace("True", "true").replace("False", "false"))
    return "required"


def _allowed(parameter) -> str:
    if parameter.choices:
        return ", ".join(_literal(f'"{c}"') for c in parameter.choices)
    if parameter.type is bool:
        return "true, false"
    return _escape(parameter.allowed)


def _row(key: str, type_name: str, default: str, allowed: str, unit: str, meaning: dict[str, str]) -> list[str]:
    """A key's row: the key, what it takes (type, default, allowed values, unit), its meaning."""
    takes = f"{type_name}; default {default}" if default != "required" else f"{type_name}; required"
    if allowed:
        takes += f"; allowed: {allowed}"
    if unit and f"[{unit}]" not in allowed:
        takes += f"; [{_escape(unit)}]"
    return [_literal(key), takes, _bars_escaped(meaning.get(key, ""))]  # (a docstring's RST, as autodoc reads it)


class ConfigDirective(SphinxDirective):
    """The controller file's keys, from the schema that validates them."""

    def run(self):
        params = importlib.import_module("srwbc_viz.control.params")
        tasks = importlib.import_module("srwbc_viz.control.tasks")
        for module in (params, tasks.base):
            self.env.note_dependency(module.__file__)
        type_names = {float: "number", bool: "boolean", str: "string"}

        rst = [".. currentmodule:: srwbc_viz.control", "", *_heading("[controller]", "-")]
        rst += [
            "Controller-wide parameters (``ControllerParams``); ``activation_width_ratio`` may also stand here, "
            "as the default of every task.",
            "",
        ]
        meaning = _attribute_docs(params.ControllerParams)
        fields = {f.name: f for f in dataclasses.fields(params.ControllerParams)}
        rows = []
        for key, p in params.CONTROLLER_PARAMETERS.items():
            if key not in fields:
                LOG.warning("controller parameter %r has no field in ControllerParams", key)
                continue
            rows.append(
                _row(key, type_names.get(p.type, p.type.__name__), _default(fields[key]), _allowed(p), p.unit, meaning)
            )
            if key not in meaning:
                LOG.warning("controller parameter %r has no meaning in ControllerParams' docstring", key)
        rst += _table(["key", "type, default, allowed", "meaning"], rows, "22 30 48")

        rst += _heading("[[task]]", "-")
        rst += ["One table per level, highest priority first (``TaskSpec``).", ""]
        meaning = _attribute_docs(tasks.TaskSpec)
        fields = {f.name: f for f in dataclasses.fields(tasks.TaskSpec)}
        kinds = ", ".join(_literal(f'"{k}"') for k in tasks.task_kinds())
        rows = [
            _row("name", "string", "required", "unique", "", meaning),
            _row("kind", "string", "required", kinds, "", meaning),
        ]
        for key, p in params.TASK_PARAMETERS.items():
            if key in ("stiffness", "damping"):  # m numbers or an m×m matrix, each entry checked by the schema
                rows.append(_row(key, "number or array", "required", _allowed(p) + " per entry", "", meaning))
                continue
            rows.append(
                _row(key, type_names.get(p.type, p.type.__name__), _default(fields[key]), _allowed(p), p.unit, meaning)
            )
        rst += _table(["key", "type, default, allowed", "meaning"], rows, "22 30 48")

        rst += _heading("Task kinds and their own keys", "-")
        rst += ["Each kind is one class in ``srwbc_viz/control/tasks/``; its keys stand in its ``[[task]]`` table.", ""]
        for kind in tasks.task_kinds():
            cls = tasks.task_kind(kind)
            rst += _heading(f'kind = "{kind}"', "~")
            summary = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ")
            rst += [
                f"``{cls.__module__}.{cls.__qualname__}``: {_escape(summary)}",
                "",
                f"Threshold unit (``max_reflected_inertia``): {_escape(cls.threshold_unit)}; "
                f"error unit: {_escape(cls.error_unit)}.",
                "",
            ]
            if cls.options:
                rst += _table(["key", "accepts"], [[_literal(k), _escape(v)] for k, v in cls.options.items()], "20 80")
            else:
                rst += ["No keys of its own.", ""]
        return _parse(self, rst)


class FileKeysDirective(SphinxDirective):
    """The keys of a robot or scenario file, from the schema its loader reads them through
    (``srwbc_viz.robot.keys.ROBOT_FILE``, ``srwbc_viz.scenario.keys.SCENARIO_FILE``): one table per top-level
    table of the file, a row per declared key (its dotted path, type, default, allowed values, unit, meaning)."""

    required_arguments = 1  # robot | scenario

    def run(self):
        module = importlib.import_module(f"srwbc_viz.{self.arguments[0]}.keys")
        schema_module = importlib.import_module("srwbc_viz.schema")
        for m in (module, schema_module):
            self.env.note_dependency(m.__file__)
        schema = module.ROBOT_FILE if self.arguments[0] == "robot" else module.SCENARIO_FILE
        rst: list[str] = []
        for top in schema.children(""):
            brackets = ("[[", "]]") if top.type == "array of tables" else ("[", "]")
            rst += _heading(f"{brackets[0]}{top.path}{brackets[1]}", "~")
            rst += [_escape(top.meaning), ""]
            rows = []
            for key in schema.keys.values():
                if key.path == top.path or not key.path.startswith(top.path + "."):
                    continue
                if key.is_table:
                    takes = key.type + ("; required" if key.default is schema_module.REQUIRED else "; optional")
                else:
                    takes = f"{key.type}; default {_literal(key.default_text)}"
                    if key.default is schema_module.REQUIRED:
                        takes = f"{key.type}; required"
                    elif isinstance(key.default, schema_module.Computed):
                        takes = f"{key.type}; default: {_escape(key.default_text)}"
                    allowed = ", ".join(_literal(f'"{c}"') for c in key.choices) or _escape(key.allowed)
                    if allowed:
                        takes += f"; allowed: {allowed}"
                    if key.unit:
                        takes += f"; [{_escape(key.unit)}]"
                rows.append([_literal(key.path), takes, _escape(key.meaning)])
            if rows:
                rst += _table(["key", "type, default, allowed", "meaning"], rows, "30 30 40")
        return _parse(self, rst)


# -- the API --------------------------------------------------------------------------------------------------


def _data_doc(name: str, package) -> tuple[str, str] | None:
    """(defining module, ``#:`` doc) of a data name exported by ``package``."""
    for module_name in sorted(
        m
        for m in importlib.import_module("sys").modules
        if m == package.__name__ or m.startswith(package.__name__ + ".")
    ):
        try:
            docs = ModuleAnalyzer.for_module(module_name).find_attr_docs()
        except Exception:  # a compiled or namespace module has no source to analyse
            continue
        doc = docs.get(("", name))
        if doc:
            return module_name, "\n".join(doc).strip()
    return None


class ApiDirective(SphinxDirective):
    """Every public name of ``srwbc_viz.control``, grouped by its defining module."""

    required_arguments = 1  # the package

    def run(self):
        package = importlib.import_module(self.arguments[0])
        groups: dict[str, list[str]] = {}
        data: dict[str, str] = {}
        for name in package.__all__:
            obj = getattr(package, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                module = obj.__module__
                if not inspect.getdoc(obj):
                    LOG.warning("%s.%s has no docstring", package.__name__, name)
            else:
                found = _data_doc(name, package)
                if found is None:
                    LOG.warning("%s.%s has no documentation comment (#:) where it is defined", package.__name__, name)
                    continue
                module, data[name] = found
            groups.setdefault(module, []).append(name)
        rst: list[str] = [f".. py:module:: {package.__name__}", ""]
        for module in sorted(groups):
            mod = importlib.import_module(module)
            self.env.note_dependency(mod.__file__)
            rst += _heading(f"``{module}``", "-")
            rst += [f".. py:module:: {module}", ""]
            rst += [_escape((inspect.getdoc(mod) or "").split("\n\n")[0].replace("\n", " ")), ""]
            for name in groups[module]:
                obj = getattr(package, name)
                target = f"{package.__name__}.{name}"
                if inspect.isclass(obj):
                    rst += [f".. autoclass:: {target}", ""]
                elif inspect.isfunction(obj):
                    rst += [f".. autofunction:: {target}", ""]
                else:
                    rst += [f".. py:data:: {name}", f"   :module: {package.__name__}", ""]
                    rst += ["   " + line for line in data[name].splitlines()] + [""]
        return _parse(self, rst)


def _resolve_exported(app, env, node, contnode):
    """``srwbc_viz.control.tasks.base.TaskSpec`` → ``srwbc_viz.control.TaskSpec`` (and its members)."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    package = importlib.import_module("srwbc_viz.control")
    if not target.startswith(package.__name__ + "."):
        return None
    parts = target.split(".")
    for i in range(2, len(parts)):
        if parts[i] in package.__all__:
            new = ".".join([package.__name__, *parts[i:]])
            if new == target:
                return None
            domain = env.get_domain("py")
            return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], new, node, contnode)
    return None


# -- the examples ---------------------------------------------------------------------------------------------


class ExamplesDirective(SphinxDirective):
    """Every ``examples/*.py``: its docstring as written (plain text), then its code."""

    def run(self):
        out: list[nodes.Node] = []
        files = sorted((REPO / "examples").glob("*.py"))
        if not files:
            out.append(nodes.paragraph(text="No examples in this checkout yet (examples/*.py)."))
        for path in files:
            self.env.note_dependency(str(path))
            source = path.read_text()
            doc = ast.get_docstring(ast.parse(source)) or ""
            if not doc:
                LOG.warning("examples/%s has no module docstring", path.name)
            section = nodes.section(ids=[nodes.make_id(f"example-{path.stem}")])
            section += nodes.title(text=f"examples/{path.name}")
            for block in doc.split("\n\n"):
                section += nodes.paragraph(text=" ".join(block.split()))
            code = nodes.literal_block(source, source, language="python")
            section += code
            out.append(section)
        return out


def _bars_escaped(line: str) -> str:
    """A ``|`` in a docstring is an absolute value or a norm (``|τ|``), never an RST substitution: escaped,
    outside inline literals."""
    parts = line.split("``")
    return "``".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))


def _bars_are_math(app, what, name, obj, options, lines):
    """Every docstring's bars as :func:`_bars_escaped` reads them."""
    lines[:] = [_bars_escaped(line) for line in lines]


def setup(app):
    app.connect("autodoc-process-docstring", _bars_are_math)
    app.add_directive("srwbc-cli", CliDirective)
    app.add_directive("srwbc-config", ConfigDirective)
    app.add_directive("srwbc-file-keys", FileKeysDirective)
    app.add_directive("srwbc-api", ApiDirective)
    app.add_directive("srwbc-examples", ExamplesDirective)
    app.connect("missing-reference", _resolve_exported)
    return {"parallel_read_safe": True, "parallel_write_safe": True}

"""The documentation site: the documented command builds it with zero warnings, internal links and anchors
resolve, every page the README links to exists, and the generated references cover what they claim.

Link checking is offline: Sphinx's ``linkcheck`` needs the network, so the build is strict instead (``-W -n``):
MyST fails on a link to a missing page or heading anchor, Sphinx on a missing image, nitpicky mode on an
unresolved ``srwbc_viz`` reference (docs/architecture.md, "The documentation site").
"""

from __future__ import annotations

import html
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from srwbc_viz.config import REPO_ROOT

README = (REPO_ROOT / "README.md").read_text()

if importlib.util.find_spec("sphinx") is None:  # CI installs .[test], which has the docs extra: there it must run
    if os.environ.get("CI") or os.environ.get("SRWBC_REQUIRE_EXTRAS") == "1":
        raise RuntimeError('tests/test_docs.py needs Sphinx (pip install -e ".[test]" or ".[docs]")')
    pytest.skip('Sphinx is not installed (pip install -e ".[docs]")', allow_module_level=True)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site as ``srwbc-viz docs`` builds it (strict: warnings are errors)."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "srwbc_viz.cli", "docs", "--out", str(out)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    assert "WARNING" not in output and "ERROR" not in output, output
    return out


def _text(fragment: str) -> str:
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", fragment)).split())


def _plain(docstring_line: str) -> str:
    """A docstring's line as the page shows it: roles and literals reduced to their text."""
    line = re.sub(r":\w+:`~[\w.]*\.(\w+)`", r"\1", docstring_line)
    line = re.sub(r":\w+:`([^`]+)`", r"\1", line)
    line = line.replace("``", "").replace("*", "")
    return " ".join(line.split())


def test_the_site_builds_without_warnings(site):
    for page in ("index", "getting-started", "gui", "paper", "own-robot", "own-loop", "task-kind", "equations"):
        assert (site / f"{page}.html").is_file(), page
    for page in ("cli", "configuration", "api", "examples", "rerun"):
        assert (site / f"{page}.html").is_file(), page


def test_every_page_the_readme_links_exists(site):
    links = [link for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README) if "://" not in link]
    assert any(link.startswith("docs/") and link.endswith(".md") for link in links), links
    for link in links:
        assert (REPO_ROOT / link).exists(), link
        path = Path(link)
        if path.parts[0] == "docs" and path.suffix in (".md", ".rst"):
            built = site.joinpath(*path.parts[1:]).with_suffix(".html")
            assert built.is_file(), f"{link} is not a page of the site"


def test_the_getting_started_page_has_the_readmes_two_commands():
    page = (REPO_ROOT / "docs" / "getting-started.md").read_text()
    for marker in ("run-command", "test-command"):
        pattern = rf"<!-- {marker} -->\s*```(?:bash|sh)?\n(.*?)\n```"
        assert re.search(pattern, page, re.S).group(1) == re.search(pattern, README, re.S).group(1), marker


def _data_doc(name: str) -> str:
    from sphinx.pycode import ModuleAnalyzer

    for module in sorted(m for m in sys.modules if m.startswith("srwbc_viz.control")):
        try:
            doc = ModuleAnalyzer.for_module(module).find_attr_docs().get(("", name))
        except Exception:
            continue
        if doc:
            return "\n".join(doc)
    return ""


def test_the_api_reference_lists_every_public_name_with_its_docstring(site):
    import srwbc_viz.control as control

    page = (site / "api.html").read_text()
    for name in control.__all__:
        anchor = f'id="srwbc_viz.control.{name}"'
        assert anchor in page, f"{name} is not in the API reference"
        obj = getattr(control, name)
        doc = inspect.getdoc(obj) if inspect.isclass(obj) or inspect.isfunction(obj) else _data_doc(name)
        assert doc, f"srwbc_viz.control.{name} has no docstring"
        start = page.index(anchor)
        shown = "".join(_text(page[start : start + 30000]).split())  # (markup leaves spaces around literals)
        first = _plain(doc.splitlines()[0])[:40]
        assert "".join(first.split()) in shown, f"{name}: {first!r} not shown after its anchor"


def test_the_cli_reference_has_every_command_and_option(site):
    import argparse

    from srwbc_viz.cli import build_parser

    shown = _text((site / "cli.html").read_text())
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert "docs" in sub.choices
    for name, command in sub.choices.items():
        assert f"srwbc-viz {name}" in shown, name
        for action in command._actions:
            for option in action.option_strings:
                assert option in shown, f"srwbc-viz {name} {option}"


def test_the_configuration_reference_has_every_key_and_kind(site):
    from srwbc_viz.control import CONTROLLER_PARAMETERS, TASK_PARAMETERS, task_kind, task_kinds

    shown = _text((site / "configuration.html").read_text())
    for key, parameter in {**CONTROLLER_PARAMETERS, **TASK_PARAMETERS}.items():
        assert key in shown, key
        for choice in parameter.choices:
            assert f'"{choice}"' in shown, (key, choice)
    for kind in task_kinds():
        assert f'kind = "{kind}"' in shown, kind
        for option in task_kind(kind).options:
            assert option in shown, (kind, option)


def test_the_examples_page_shows_every_example(site):
    shown = _text((site / "examples.html").read_text())
    for path in sorted((REPO_ROOT / "examples").glob("*.py")):
        assert f"examples/{path.name}" in shown, path.name


def test_the_configuration_reference_has_every_robot_and_scenario_key_with_its_default(site):
    from srwbc_viz.robot.keys import ROBOT_FILE
    from srwbc_viz.scenario.keys import SCENARIO_FILE

    shown = _text((site / "configuration.html").read_text())
    for heading in ("robot.toml", "Scenario files", "[robot]", "[platform]", "[limits]", "[scenario]", "[[event]]"):
        assert f"{heading} ¶" in shown, heading
    for schema in (ROBOT_FILE, SCENARIO_FILE):
        for key in schema.keys.values():
            if not key.parent:  # (a top-level table is a heading)
                continue
            row = f"{key.path} {key.type};"
            assert row in shown, row
            cell = "".join(shown[shown.index(row) : shown.index(row) + 400].split())
            if not key.is_table:
                assert "".join(key.default_text.split()) in cell, (key.path, key.default_text)
            for choice in key.choices:
                assert f'"{choice}"' in cell, (key.path, choice)
            if key.unit:
                assert f"[{''.join(key.unit.split())}]" in cell, (key.path, key.unit)


def test_the_own_robot_page_links_the_generated_keys_instead_of_a_table(site):
    page = (REPO_ROOT / "docs" / "own-robot.md").read_text()
    assert "| key |" not in page
    assert 'href="configuration.html#robot-file-keys"' in (site / "own-robot.html").read_text()

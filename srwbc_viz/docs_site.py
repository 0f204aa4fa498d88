"""``srwbc-viz docs``: build the documentation site (Sphinx, ``docs/``) and serve it locally.

The build is the one CI checks (``tests/test_docs.py``): HTML, a fresh environment, nitpicky references and
warnings as errors (``-E -n -W``), so a broken internal link, a missing anchor or image, an unresolved
``srwbc_viz`` reference or a docstring that does not parse fails it. It needs a source checkout (``docs/``
is not in the wheel) and the ``docs`` extra (``pip install -e ".[docs]"``; the ``test`` extra has it too).
"""

from __future__ import annotations

import functools
import http.server
from pathlib import Path

from srwbc_viz.config import REPO_ROOT
from srwbc_viz.errors import SrwbcError

__all__ = ["DOCS_SOURCE", "build", "serve", "sphinx_arguments"]

DOCS_SOURCE = REPO_ROOT / "docs"


def sphinx_arguments(out: str | Path, strict: bool = True) -> list[str]:
    """The arguments of ``sphinx-build`` for the site into ``out`` (strict: ``-W -n``, all warnings shown)."""
    strictness = ["-n", "-W", "--keep-going"] if strict else []
    return ["-b", "html", "-E", "-q", *strictness, str(DOCS_SOURCE), str(out)]


def build(out: str | Path, strict: bool = True) -> int:
    """Build the site into ``out``; 0 when it built (with ``strict``: without a warning)."""
    if not (DOCS_SOURCE / "conf.py").is_file():
        raise SrwbcError(f"no documentation sources at {DOCS_SOURCE}: srwbc-viz docs needs a source checkout")
    try:
        from sphinx.cmd.build import build_main
    except ImportError:
        raise SrwbcError('the docs need Sphinx: pip install -e ".[docs]"') from None
    return build_main(sphinx_arguments(out, strict))


def serve(out: str | Path, host: str = "127.0.0.1", port: int = 8000) -> int:
    """Serve the built site at http://host:port until Ctrl-C."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    try:
        server = http.server.ThreadingHTTPServer((host, port), handler)
    except OSError as exc:
        raise SrwbcError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
    print(f"the documentation at http://{host}:{port}/  (Ctrl-C to stop)")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0

"""Generated documentation is current."""
from telecosim.fmus.builder.docs import DOC_PATH, units_markdown


def test_units_doc_is_generated_from_the_declarations():
    assert DOC_PATH.read_text(encoding="utf-8") == units_markdown(), "run: python -m telecosim.fmus.builder.docs"


FORBIDDEN = ("../" + "shared", "DESIGN" + ".md")   # spelled apart, so that this file does not name them


def test_the_design_is_in_the_repository():
    """Users have no team folder: every design reference points at docs/design.md, which exists."""
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    assert (root / "docs" / "design.md").is_file()
    offenders = []
    for path in root.rglob("*"):
        if (path.suffix in {".py", ".md", ".yaml", ".c", ".h", ".toml"} and ".venv" not in path.parts
                and "build" not in path.parts and path.is_file()):
            text = path.read_text(encoding="utf-8", errors="replace")
            if any(word in text for word in FORBIDDEN):
                offenders.append(str(path.relative_to(root)))
    assert not offenders, offenders


# --- docs/performance.md is a reference: its history is CHANGELOG.md, no doc cites a commit ---------------

import json  # noqa: E402
import pytest  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HEX_WORD = re.compile(r"\b[0-9a-f]{7,40}\b")


def _doc_files():
    return [p for p in sorted((ROOT / "docs").rglob("*")) if p.is_file() and p.suffix in {".md", ".py", ".txt"}]


def _commits(words):
    """The words that name a commit of this repository (git's batch check; none without git)."""
    words = sorted(set(words))
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "cat-file", "--batch-check"], capture_output=True, text=True,
                             encoding="utf-8",
                             input="".join(f"{w}^{{commit}}\n" for w in words), timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return set()
    return {w for w, line in zip(words, out.splitlines()) if not line.endswith("missing") and " commit " in line}


def test_no_doc_cites_a_commit_hash():
    """A hash (a word of 7-40 hex digits with a letter and a digit, or any such word git knows as a commit)
    belongs in CHANGELOG.md: the docs say what is, not which commit did it."""
    cited = {}
    for path in _doc_files():
        for word in HEX_WORD.findall(path.read_text(encoding="utf-8")):
            cited.setdefault(word, []).append(str(path.relative_to(ROOT)))
    mixed = {w for w in cited if re.search(r"[a-f]", w) and re.search(r"[0-9]", w)}
    hashes = mixed | _commits(cited)
    assert not hashes, {w: cited[w] for w in sorted(hashes)}


def test_performance_doc_is_a_reference_under_300_lines():
    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) < 300
    assert not re.search(r"(?i)\b(first|second) pass\b", text), "a lab notebook's passes: CHANGELOG.md"
    assert (ROOT / "CHANGELOG.md").is_file()


def _headings(path):
    return {m.group(1).strip() for m in re.finditer(r"^#+ (.+)$", path.read_text(encoding="utf-8"), re.M)}


def test_every_link_to_a_section_of_performance_md_exists():
    """A section of performance.md named (in italics after the file name) anywhere in the docs, the README, the
    code or the scenarios is one of its headings."""
    headings = _headings(ROOT / "docs" / "performance.md")
    link = re.compile(r"performance\.md`?\)?,?\s+\*([^*]+)\*")
    missing = []
    for path in [ROOT / "README.md", *_doc_files(), *(ROOT / "benchmarks").glob("*.py"),
                 *(ROOT / d for d in ("telecosim", "orchestrator", "fmus", "models", "scenarios", "tests"))]:
        for file in ([path] if path.is_file() else [p for p in path.rglob("*") if p.suffix in {".py", ".md", ".yaml"}]):
            for section in link.findall(file.read_text(encoding="utf-8", errors="replace")):
                if " ".join(section.split()) not in headings:
                    missing.append((str(file.relative_to(ROOT)), section))
    assert not missing, missing


# Run in a child: each benchmark's main() up to its argument parser, which records the options it defines.
OPTIONS_OF = r"""
import argparse, json, runpy, sys
class Parsed(Exception):
    pass
def parse_args(self, args=None, namespace=None):
    raise Parsed(sorted(self._option_string_actions))
argparse.ArgumentParser.parse_args = parse_args
options = {}
sys.path.insert(0, sys.argv[1].rsplit("/", 1)[0])     # a script's own folder first, as for `python SCRIPT`
for path in sys.argv[1:]:
    sys.argv = [path]
    try:
        runpy.run_path(path, run_name="__main__")
    except Parsed as parsed:
        options[path.rsplit("/", 1)[-1]] = parsed.args[0]
print(json.dumps(options))
"""


def test_the_benchmark_options_performance_md_names_exist(tmp_path):
    """Every `--option` that docs/performance.md gives a benchmark script is one of that script's options."""
    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    named = {}
    for script, rest in re.findall(r"\b([a-z_]+\.py)\b([^`\n]*)", text):
        if script != "harness.py" and (ROOT / "benchmarks" / script).is_file():
            named.setdefault(script, set()).update(re.findall(r"(--[a-z][a-z0-9-]*)", rest))
    assert len(named) >= 18, sorted(named)
    proc = subprocess.run([sys.executable, "-c", OPTIONS_OF, *(str(ROOT / "benchmarks" / s) for s in sorted(named))],
                          cwd=tmp_path, capture_output=True, text=True, encoding="utf-8", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    options = json.loads(proc.stdout.strip().splitlines()[-1])
    unknown = {s: sorted(flags - set(options[s])) for s, flags in named.items() if flags - set(options[s])}
    assert not unknown, unknown


def test_the_two_tree_recipe_of_performance_md_runs(tmp_path):
    """The shell lines under 'For checkouts of your own' run as written (HEAD for REF, a temporary folder for
    /tmp/base, 0.2 s runs): a worktree built by its own CLI, both benchmarks on it, the worktree removed."""
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode:
        pytest.skip("not a git checkout")
    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    block = re.search(r"For checkouts of your own.*?\n\n((?:      [^\n]*\n)+)", text, re.S).group(1)
    base = tmp_path / "base"
    script = (block.replace("REF", "HEAD").replace("/tmp/base", str(base))
              .replace("--seconds 10 --repeats 7", "--seconds 0.2 --repeats 1")
              .replace("--tree " + str(base), f"--tree {base} --seconds 0.2"))
    try:
        proc = subprocess.run(["bash", "-euc", script], cwd=ROOT, capture_output=True, text=True, encoding="utf-8",
                              timeout=900)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "CPU of the master's process" in proc.stdout and f"the code and build of {base}" in proc.stdout
    assert not base.exists()

"""tools._common: the tools' one error type and --readme's section replacement."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools import accuracy, bench, gallery, inspect
from tools._common import ToolError, check_section, parse_size, replace_section

ROOT = Path(__file__).resolve().parents[2]


README = """# Title

intro
<!-- begin gallery table -->
| old | table |
|---|---|
<!-- end gallery table -->

between
<!-- begin accuracy table -->
<!-- end accuracy table -->
end
"""


# --------------------------------------------------------------------------
# replace_section


def test_replace_section_replaces_only_between_the_markers(tmp_path):
    path = tmp_path / "README.md"
    path.write_text(README)
    assert replace_section(path, "gallery table", "| new |\n|---|") == path
    assert path.read_text() == README.replace("| old | table |\n|---|---|\n", "| new |\n|---|\n")
    # an empty section takes text too; the other section is left alone
    replace_section(path, "accuracy table", "A\n")
    text = path.read_text()
    assert text.count("| new |") == 1 and text.count("A\n") == 1
    assert text.endswith("<!-- begin accuracy table -->\nA\n<!-- end accuracy table -->\nend\n")
    assert text.startswith("# Title\n\nintro\n<!-- begin gallery table -->\n| new |\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]  # no temporary file left


def test_replace_section_twice_is_the_same_as_once(tmp_path):
    path = tmp_path / "README.md"
    path.write_text(README)
    replace_section(path, "gallery table", "| t |")
    once = path.read_text()
    replace_section(path, "gallery table", "| t |")
    assert path.read_text() == once and once.count("| t |") == 1


def test_replace_section_keeps_windows_line_ends(tmp_path):
    path = tmp_path / "README.md"
    path.write_bytes(README.replace("\n", "\r\n").encode())
    replace_section(path, "gallery table", "| t |\n")
    data = path.read_bytes()
    assert b"<!-- begin gallery table -->\r\n| t |\n<!-- end gallery table -->\r\n" in data
    assert b"| old |" not in data


@pytest.mark.parametrize("text, fragment", [
    (README.replace("<!-- begin gallery table -->\n", ""), "no line '<!-- begin gallery table -->'"),
    (README.replace("<!-- end gallery table -->\n", ""), "no line '<!-- end gallery table -->'"),
    ("# nothing here\n", "no line '<!-- begin gallery table -->'"),
    (README + "<!-- begin gallery table -->\n", "appears 2 times, it must appear once"),
    ("<!-- end gallery table -->\n<!-- begin gallery table -->\n",
     "'<!-- end gallery table -->' comes before '<!-- begin gallery table -->'"),
], ids=["no begin", "no end", "no markers", "twice", "reversed"])
def test_replace_section_needs_each_marker_once(tmp_path, text, fragment):
    path = tmp_path / "README.md"
    path.write_text(text)
    for call in (lambda: replace_section(path, "gallery table", "new"),
                 lambda: check_section(path, "gallery table")):
        with pytest.raises(ToolError, match="README.md: ") as info:
            call()
        assert fragment in str(info.value) and "\n" not in str(info.value)
    assert path.read_text() == text  # untouched


def test_replace_section_of_a_missing_file(tmp_path):
    with pytest.raises(ToolError, match="no such file"):
        replace_section(tmp_path / "README.md", "gallery table", "x")
    with pytest.raises(ToolError, match="is a folder"):
        check_section(tmp_path, "gallery table")


# --------------------------------------------------------------------------
# one error type, one size parser


def test_the_tools_share_one_error_type():
    assert issubclass(ToolError, ValueError)
    assert accuracy.ToolError is inspect.ToolError is gallery.ToolError is ToolError
    with pytest.raises(ToolError, match=r"--window sides must be in 1\.\.4096, got '0x3'"):
        parse_size("0x3", "--window", limit=4096)
    assert parse_size("640x480") == (640, 480)


def readme(tmp_path, *names):
    path = tmp_path / "README.md"
    path.write_text("top\n" + "".join(f"<!-- begin {n} -->\nold\n<!-- end {n} -->\n" for n in names)
                    + "bottom\n")
    return path


@pytest.mark.parametrize("main, argv", [
    (accuracy.main, ["--size", "8x6"]),
    (gallery.main, ["--size", "8x6", "--scene", "paper_cube"]),
    (bench.main, ["--sizes", "8x6", "--scenes", "glass"]),
], ids=["accuracy", "gallery", "bench"])
def test_readme_without_markers_fails_before_any_work(tmp_path, capsys, monkeypatch, main, argv):
    path = readme(tmp_path, "other table")
    monkeypatch.chdir(tmp_path)  # --readme alone means README.md here
    assert main([*argv, "--out" if main is not bench.main else "--json", str(tmp_path / "o"),
                 "--readme"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: README.md: no line '<!-- begin ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]  # nothing rendered or written
    assert path.read_text() == "top\n<!-- begin other table -->\nold\n<!-- end other table -->\nbottom\n"


def test_gallery_writes_its_table_into_the_readme(tmp_path, capsys):
    path = readme(tmp_path, "gallery table", "accuracy table")
    assert gallery.main(["--out", str(tmp_path / "g"), "--size", "32x24", "--scene", "paper_cube",
                         "--readme", str(path)]) == 0
    table = capsys.readouterr().out.strip()
    assert table.startswith("| scene | still |")
    assert path.read_text() == ("top\n<!-- begin gallery table -->\n" + table + "\n"
                                "<!-- end gallery table -->\n<!-- begin accuracy table -->\nold\n"
                                "<!-- end accuracy table -->\nbottom\n")


def test_accuracy_writes_its_markdown_table_into_the_readme(tmp_path, capsys):
    path = readme(tmp_path, "accuracy table")
    scene = ROOT / "scenes" / "accuracy" / "slab.toml"
    args = [str(scene), "--size", "16x12", "--hit-test", "paper", "--out", str(tmp_path / "o")]
    assert accuracy.main([*args, "--readme", str(path)]) == 0
    printed = capsys.readouterr().out
    assert not printed.startswith("|")  # the text table on stdout, as without --readme
    lines = path.read_text().splitlines()
    assert lines[:2] == ["top", "<!-- begin accuracy table -->"] and lines[-2:] == [
        "<!-- end accuracy table -->", "bottom"]
    table = lines[2:-2]
    assert len(table) == 3 and all(line.startswith("|") for line in table)
    assert table[0].startswith("| scene | size | hit test |") and "| slab | 16x12 | paper |" in table[2]
    assert table[0].endswith("| MAE (8-bit) | clusters |")  # no times: a rerun writes the same table
    assert accuracy.main([*args, "--guard-bands", "0,0.1", "--readme", str(path)]) == 2
    assert "not a --guard-bands sweep" in capsys.readouterr().err


def test_bench_writes_its_table_into_the_readme(tmp_path, capsys):
    path = readme(tmp_path, "performance table")
    assert bench.main(["--sizes", "16x12", "--scenes", "glass", "--repeat", "1", "--no-reference",
                       "--readme", str(path)]) == 0
    printed = capsys.readouterr().out.strip()
    assert printed.startswith("| scene | size |")
    # the table as printed, under a caption with the date, the cores and the command
    head, table = path.read_text().split("<!-- begin performance table -->\n")
    caption, rest = table.split("\n\n", 1)
    assert head == "top\n" and rest == f"{printed}\n<!-- end performance table -->\nbottom\n"
    assert caption.startswith("Measured ") and caption.endswith(
        f"`python -m tools.bench --sizes 16x12 --scenes glass --repeat 1 --no-reference --readme {path}`.")


def test_bench_mistakes_are_one_line(capsys):
    assert bench.main(["--sizes", "big"]) == 2
    assert capsys.readouterr().err == "error: --sizes must be a comma-separated list of WxH, got 'big'\n"
    assert bench.main(["--scenes", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: unknown scene 'nope' (known: glass")

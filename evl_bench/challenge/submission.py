"""Submitted agents: pack a plugin into an archive (participant), open it under limits and install it
into a fresh virtual environment (host), and count submissions per agent and round.

An archive is a ``.tar.gz`` holding ``submission.json`` (the manifest: format, name, version, kind,
entry, requirements, every member with its sha256, and ``code_sha256`` over them) and the members:

- kind ``"file"``: a plugin file (``agent.py``, entry ``agent.py`` or ``agent.py:Class``) and the
  files it needs beside it (``include``: weights, sibling modules), at their paths relative to its
  folder;
- kind ``"wheel"``: one wheel built from a project folder (entry ``module:Class``).

``open_submission`` reads the archive as a stream (``tarfile`` mode ``"r|"`` over ``gzip.GzipFile``)
and enforces every limit of ``SubmissionLimits`` while it reads, in chunks, with bounded memory: a small archive whose
member inflates to a gigabyte is rejected once the member cap is passed, without reading further.
Every failure raises ``SubmissionError`` with one line that says what to fix.
"""

from __future__ import annotations

import configparser
import contextlib
import dataclasses
import fcntl
import gzip
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import zipfile
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import IO, Any, cast

from packaging.requirements import InvalidRequirement, Requirement
from packaging.version import InvalidVersion, Version

from evl_bench.agents.base import id_problem
from evl_bench.agents.sandbox import HOST_BINDS, HOST_PTH

__all__ = [
    "DEFAULT_LIMITS", "FORMAT_VERSION", "MANIFEST_NAME", "InstalledAgent", "Manifest", "Member", "SubmissionError",
    "SubmissionLimits", "code_sha256", "install", "ledger_path", "open_submission", "pack",
    "record_submission", "submissions_used",
]  # fmt: skip

FORMAT_VERSION = 1
MANIFEST_NAME = "submission.json"
KINDS = ("file", "wheel")
MiB = 1 << 20
CHUNK = 256 * 1024  # bytes read per step when copying a member out of the archive
_HEADER_MEMBER_BYTES = 64 * 1024  # a pax / GNU long-name header tarfile reads into memory at once
_COMPONENT = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._+-]*")  # each used with fullmatch
_MAX_PATH = 240
_MAX_DEPTH = 16
_ENTRY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")
_CLASS = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_KIND_NAMES = {
    tarfile.SYMTYPE: "a symbolic link",
    tarfile.LNKTYPE: "a hard link",
    tarfile.CHRTYPE: "a character device",
    tarfile.BLKTYPE: "a block device",
    tarfile.FIFOTYPE: "a fifo",
    tarfile.CONTTYPE: "a contiguous file",
    tarfile.GNUTYPE_SPARSE: "a sparse file",
}


class SubmissionError(ValueError):
    """A submission that cannot be packed, opened or installed; the one-line message says what to fix."""


@dataclass(frozen=True)
class SubmissionLimits:
    """What the host accepts (EvalAI-like); every one is enforced while the archive streams."""

    archive_bytes: int = 64 * MiB  # the .tar.gz on disk
    members: int = 256  # entries of the archive, folders and the manifest included
    member_bytes: int = 32 * MiB  # one member, uncompressed (counted as it is read)
    total_bytes: int = 256 * MiB  # all members, uncompressed
    manifest_bytes: int = 1 * MiB  # submission.json


DEFAULT_LIMITS = SubmissionLimits()


@dataclass(frozen=True)
class Member:
    path: str  # relative POSIX path inside the archive
    sha256: str  # hex
    size: int


@dataclass(frozen=True)
class Manifest:
    """What ``submission.json`` declares; ``root`` is the folder holding the members once opened."""

    name: str
    version: str
    kind: str  # "file" | "wheel"
    entry: str  # "agent.py[:Class]" (file) or "module:Class" (wheel)
    requires: tuple[str, ...]
    members: tuple[Member, ...]
    code_sha256: str
    root: Path | None = field(default=None, compare=False)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT_VERSION,
            "name": self.name,
            "version": self.version,
            "kind": self.kind,
            "entry": self.entry,
            "requires": list(self.requires),
            "members": [{"path": m.path, "sha256": m.sha256, "size": m.size} for m in self.members],
            "code_sha256": self.code_sha256,
        }


@dataclass(frozen=True)
class InstalledAgent:
    """A submission installed on the host: run ``agent_spec`` with ``python``."""

    python: str  # the venv's interpreter
    agent_spec: str  # a file path (kind file) or module:Class (kind wheel)
    venv: str
    identity: dict[str, str]


# ---------------------------------------------------------------------------------------------- checks


def check_member_path(path: str) -> str:
    """``path`` if it is a safe relative member name, else SubmissionError (absolute, '..', odd characters)."""
    if not path or path.startswith("/") or re.match(r"^[A-Za-z]:", path):
        raise SubmissionError(
            f"member {path!r}: absolute paths are not allowed; use paths relative to the plugin"
        )
    parts = path.split("/")
    if ".." in parts:
        raise SubmissionError(
            f"member {path!r}: '..' is not allowed; keep every file inside the plugin's folder"
        )
    if len(path) > _MAX_PATH or len(parts) > _MAX_DEPTH:
        raise SubmissionError(
            f"member {path[:60]!r}...: path too long (at most {_MAX_PATH} characters, {_MAX_DEPTH} levels)"
        )
    bad = [p for p in parts if not _COMPONENT.fullmatch(p)]
    if bad:
        raise SubmissionError(
            f"member {path!r}: name {bad[0]!r} has characters other than letters, digits, '.', '_', '+', '-' "
            "(or starts with '.', '+', '-'); rename it"
        )
    return path


def check_requirement(text: str) -> str:
    """The normalised PEP 508 string of ``text``, else SubmissionError; a direct reference
    (``name @ URL``: a local path, an archive, a VCS) is refused, since pip would build it on the host,
    outside the sandbox, running its ``setup.py``."""
    try:
        req = Requirement(text)
    except InvalidRequirement as e:
        why = str(e).splitlines()[0] if str(e) else "invalid"
        raise SubmissionError(
            f"requirement {text!r} is not a PEP 508 requirement ({why}); e.g. 'scikit-learn>=1.4'"
        ) from None
    if req.url is not None:
        raise SubmissionError(
            f"requirement {text!r} is a direct reference (name @ URL); the host installs wheels from the "
            "package index only: require it by name and version, or pack its code with --include"
        )
    return str(req)


def check_name_version(name: str, version: str) -> None:
    """SubmissionError unless ``name`` is an agent name and ``version`` a PEP 440 version, each in full
    (``agents.base.ID_KINDS``: no trailing newline, no space, no control character)."""
    problem = id_problem("name", name, "name")
    if problem is not None:
        raise SubmissionError(f"{problem} (it names the results folder)")
    try:
        Version(version)
    except InvalidVersion:
        raise SubmissionError(f"version {version!r} is not a PEP 440 version; e.g. 1.0 or 0.3.1") from None
    problem = id_problem("version", version, "version")
    if problem is not None:
        raise SubmissionError(f"{problem}, e.g. 1.0 or 0.3.1")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def code_sha256(members: Iterable[Member]) -> str:
    """sha256 over the sorted lines "path sha256\\n" of the members: the submission's code identity."""
    lines = sorted(f"{m.path} {m.sha256}\n" for m in members)
    return hashlib.sha256("".join(lines).encode()).hexdigest()


# ------------------------------------------------------------------------------------------------ pack


def pack(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    name: str,
    version: str,
    requires: Sequence[str] = (),
    include: Sequence[str] = (),
    entry: str | None = None,
) -> Path:
    """Write the submission archive ``out`` (.tar.gz) for ``source``: a plugin file ``agent.py[:Class]``
    with ``include`` files beside it, or a project folder (pyproject.toml) built into a wheel."""
    check_name_version(name, version)
    reqs = tuple(check_requirement(r) for r in requires)
    text = str(source)
    stem, sep, cls = text.rpartition(".py:")
    path = Path(stem + ".py") if sep else Path(text)
    with tempfile.TemporaryDirectory(prefix="evl-submit-") as tmp:
        if path.is_dir():
            if include:
                raise SubmissionError(
                    "--include is for a plugin file; a project carries its files in its wheel (package data)"
                )
            root, files, entry = _build_wheel(path, Path(tmp), entry)
            kind = "wheel"
        elif path.is_file() and path.suffix == ".py":
            if entry is not None:
                raise SubmissionError(f"--entry is for a project folder; name the class as {path.name}:Class")
            if sep and not _CLASS.fullmatch(cls):
                raise SubmissionError(f"{text!r}: {cls!r} is not a class name")
            root, kind = path.resolve().parent, "file"
            files = [path.name, *_included(root, include)]
            entry = path.name + (f":{cls}" if sep else "")
        else:
            raise SubmissionError(f"{text}: not a plugin .py file nor a project folder with pyproject.toml")
        members = tuple(
            Member(check_member_path(f), sha256_file(root / f), (root / f).stat().st_size)
            for f in dict.fromkeys(files)
        )
        if MANIFEST_NAME in (m.path for m in members):
            raise SubmissionError(f"a member may not be named {MANIFEST_NAME}; rename it")
        manifest = Manifest(name, version, kind, entry, reqs, members, code_sha256(members))
        out_path = Path(out)
        _write_archive(out_path, manifest, root)
    with tempfile.TemporaryDirectory(prefix="evl-submit-check-") as tmp:
        open_submission(out_path, Path(tmp) / "x")  # what the host will check, checked here first
    return out_path


def _included(root: Path, include: Sequence[str]) -> list[str]:
    """The member paths of ``include`` (files, or folders expanded to their files), relative to ``root``."""
    out: list[str] = []
    for item in include:
        check_member_path(PurePosixPath(item).as_posix())
        p = root / item
        if not p.resolve().is_relative_to(root):
            raise SubmissionError(f"--include {item}: resolves outside the plugin's folder {root}")
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.is_file() and "__pycache__" not in q.parts)
            out.extend(q.relative_to(root).as_posix() for q in found)
        elif p.is_file():
            out.append(PurePosixPath(item).as_posix())
        else:
            raise SubmissionError(f"--include {item}: no such file in {root}")
    return out


def _build_wheel(project: Path, tmp: Path, entry: str | None) -> tuple[Path, list[str], str]:
    """Build ``project`` into one wheel in ``tmp``; its entry from ``entry`` or its single
    ``evl_bench.agents`` entry point."""
    if not (project / "pyproject.toml").is_file():
        raise SubmissionError(
            f"{project}: a project folder needs a pyproject.toml (or give the plugin's .py file)"
        )
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "--no-build-isolation",
        "-q",
        "-w",
        str(tmp),
        str(project),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    wheels = sorted(tmp.glob("*.whl"))
    if done.returncode != 0 or len(wheels) != 1:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise SubmissionError(f"building a wheel of {project} failed ({tail}); check `pip wheel {project}`")
    if entry is None:
        points = _wheel_agents(wheels[0])
        if len(points) != 1:
            found = ", ".join(points) or "none"
            raise SubmissionError(
                f"{project}: give --entry module:Class (the wheel has {len(points)} evl_bench.agents entry points: {found})"
            )
        entry = next(iter(points.values()))
    if not _ENTRY.fullmatch(entry):
        raise SubmissionError(f"entry {entry!r} must look like package.module:Class")
    return tmp, [wheels[0].name], entry


def _wheel_agents(wheel: Path) -> dict[str, str]:
    """The wheel's ``evl_bench.agents`` entry points (name -> module:Class)."""
    with zipfile.ZipFile(wheel) as z:
        names = [n for n in z.namelist() if n.count("/") == 1 and n.endswith(".dist-info/entry_points.txt")]
        if not names:
            return {}
        parser = configparser.ConfigParser(delimiters=("=",))
        parser.optionxform = str  # type: ignore[assignment,method-assign]
        parser.read_string(z.read(names[0]).decode())
    return dict(parser["evl_bench.agents"]) if parser.has_section("evl_bench.agents") else {}


def _write_archive(out: Path, manifest: Manifest, root: Path) -> None:
    """A reproducible .tar.gz: the manifest first, then the members; no owners, times or modes."""

    def info(name: str, size: int) -> tarfile.TarInfo:
        t = tarfile.TarInfo(name)
        t.size, t.mode, t.mtime = size, 0o644, 0
        return t

    out.parent.mkdir(parents=True, exist_ok=True)
    data = json.dumps(manifest.to_json(), indent=1, sort_keys=True).encode() + b"\n"
    with out.open("wb") as raw, gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) as gz:
        with tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar:
            tar.addfile(info(MANIFEST_NAME, len(data)), io.BytesIO(data))
            for m in manifest.members:
                with (root / m.path).open("rb") as f:
                    tar.addfile(info(m.path, m.size), f)


# ------------------------------------------------------------------------------------------------ open


class _CappedReader(io.RawIOBase):
    """The compressed archive, read with a byte cap (it may grow after it was measured)."""

    def __init__(self, raw: IO[bytes], cap: int) -> None:
        self.raw, self.cap, self.count = raw, cap, 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = self.raw.readinto(buffer)  # type: ignore[attr-defined]
        self.count += n
        if self.count > self.cap:
            raise SubmissionError(f"the archive is larger than {_mib(self.cap)}; make it smaller")
        return int(n)


class _BoundedTarInfo(tarfile.TarInfo):
    """Refuses the tar headers that tarfile would read into memory whole (pax, GNU long names) when big."""

    def _proc_member(self, tarfile_: tarfile.TarFile) -> tarfile.TarInfo:
        header_types = (
            tarfile.XHDTYPE,
            tarfile.XGLTYPE,
            tarfile.SOLARIS_XHDTYPE,
            tarfile.GNUTYPE_LONGNAME,
            tarfile.GNUTYPE_LONGLINK,
        )
        if self.type in header_types and self.size > _HEADER_MEMBER_BYTES:
            raise SubmissionError(
                f"the archive has an extended header of {self.size} bytes; pack it with `evl-bench submit`"
            )
        return cast(tarfile.TarInfo, super()._proc_member(tarfile_))  # type: ignore[misc]


def _mib(n: int) -> str:
    return f"{n / MiB:g} MiB"


def check_archive_size(path: Path, limits: SubmissionLimits, remake: str = "`evl-bench submit`") -> None:
    """SubmissionError unless ``path`` is a file within ``limits.archive_bytes``."""
    if not path.is_file():
        raise SubmissionError(f"{path}: no such file (make one with {remake})")
    if path.stat().st_size > limits.archive_bytes:
        raise SubmissionError(
            f"{path}: {path.stat().st_size} bytes, over the {_mib(limits.archive_bytes)} archive limit; leave out what is not needed"
        )


def open_submission(
    archive: str | os.PathLike[str],
    dest: str | os.PathLike[str],
    limits: SubmissionLimits = DEFAULT_LIMITS,
) -> Manifest:
    """Extract ``archive`` into the new folder ``dest`` (manifest at ``dest/submission.json``, members
    under ``dest/files/``), enforcing ``limits`` while streaming, then check the manifest against the
    members. SubmissionError on any problem (``dest`` is then removed)."""
    path, dest = Path(archive), Path(dest)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such submission file (make one with `evl-bench submit`)")
    check_archive_size(path, limits)
    if dest.exists() and any(dest.iterdir()):
        raise SubmissionError(f"{dest}: folder not empty; give a new folder to open the submission in")
    dest.mkdir(parents=True, exist_ok=True)
    try:
        sizes = _extract(path, dest, limits)
        return _check_manifest(dest, sizes)
    except BaseException:
        shutil.rmtree(dest, ignore_errors=True)
        raise


def _extract(path: Path, dest: Path, limits: SubmissionLimits) -> dict[str, tuple[str, int]]:
    """Stream the archive's members into ``dest``; returns path -> (sha256, size) of its files."""

    def target(name: str) -> Path:
        return dest / MANIFEST_NAME if name == MANIFEST_NAME else dest / "files" / name

    def open_file(name: str) -> IO[bytes]:
        target(name).parent.mkdir(parents=True, exist_ok=True)
        return target(name).open("xb")

    return stream_archive(
        path,
        limits,
        open_file,
        lambda name: (dest / "files" / name).mkdir(parents=True, exist_ok=True),
        special={MANIFEST_NAME: limits.manifest_bytes},
    )


def stream_archive(
    path: Path,
    limits: SubmissionLimits,
    open_file: Callable[[str], IO[bytes]],
    make_folder: Callable[[str], None] = lambda name: None,
    special: dict[str, int] | None = None,
    remake: str = "`evl-bench submit`",
) -> dict[str, tuple[str, int]]:
    """Stream the ``.tar.gz`` at ``path`` member by member under ``limits`` (the compressed bytes read,
    the members, each member's and all members' bytes as actually inflated, the tar headers), writing
    each file to ``open_file(name)`` in chunks; ``special`` caps named members differently (a
    manifest). Only regular files and folders with safe relative names (``check_member_path``), each
    once. Returns name -> (sha256, size) of its files; SubmissionError on any problem, with ``remake``
    as the advice for an unreadable archive. Shared by submissions and result bundles."""
    files: dict[str, tuple[str, int]] = {}
    names: set[str] = set()
    folders: set[str] = set()  # named or implied by a file's path
    total = 0
    with path.open("rb") as raw, contextlib.ExitStack() as stack:
        try:
            # Our own gunzip (not mode "r|gz"): GzipFile.read(n) inflates at most n bytes at a time,
            # where tarfile's own stream inflates each 10 KiB it reads whole (10 MiB of zeros).
            reader = _CappedReader(raw, limits.archive_bytes)
            gz = stack.enter_context(gzip.GzipFile(fileobj=cast(IO[bytes], reader), mode="rb"))
            tar = stack.enter_context(tarfile.open(fileobj=gz, mode="r|", tarinfo=_BoundedTarInfo))
            for n, info in enumerate(tar, start=1):
                if n > limits.members:
                    raise SubmissionError(
                        f"the archive has more than {limits.members} members; pack fewer files"
                    )
                name = _check_kind_and_name(info, names, folders, files)
                if info.isdir():
                    make_folder(name)
                    continue
                cap = (special or {}).get(name, limits.member_bytes)
                with open_file(name) as out:
                    digest, size = _copy_member(tar, info, out, cap, limits.total_bytes - total)
                total += size
                files[name] = (digest, size)
        except (tarfile.TarError, EOFError, OSError, zlib.error) as e:
            raise SubmissionError(
                f"{path}: not a readable .tar.gz ({type(e).__name__}: {e}); make it with {remake}"
            ) from None
    return files


def _check_kind_and_name(
    info: tarfile.TarInfo, names: set[str], folders: set[str], files: dict[str, Any]
) -> str:
    kind = _KIND_NAMES.get(info.type, f"a member of tar type {info.type!r}")
    if not (info.isdir() or info.type in (tarfile.REGTYPE, tarfile.AREGTYPE)):
        raise SubmissionError(f"member {info.name!r} is {kind}; only regular files and folders are allowed")
    name = check_member_path(info.name.rstrip("/") if info.isdir() else info.name)
    parents = [p.as_posix() for p in PurePosixPath(name).parents if p.as_posix() != "."]
    if name in names:
        raise SubmissionError(f"member {name!r} appears twice in the archive; pack each file once")
    if (
        (info.isdir() and name in files)
        or (not info.isdir() and name in folders)
        or any(p in files for p in parents)
    ):
        raise SubmissionError(f"member {name!r} is both a file and a folder in the archive")
    if name == MANIFEST_NAME and info.isdir():
        raise SubmissionError(f"{MANIFEST_NAME} must be a file")
    names.add(name)
    folders.update(parents)
    if info.isdir():
        folders.add(name)
    return name


def _copy_member(
    tar: tarfile.TarFile, info: tarfile.TarInfo, out: IO[bytes], cap: int, room: int
) -> tuple[str, int]:
    """Copy one member to ``out`` in chunks, counting the bytes actually read against ``cap`` (this
    member) and ``room`` (what the total limit leaves); stops as soon as either is passed."""
    src = tar.extractfile(info)
    if src is None:
        raise SubmissionError(f"member {info.name!r} has no data")
    h, size = hashlib.sha256(), 0
    while chunk := src.read(CHUNK):
        size += len(chunk)
        if size > cap:
            raise SubmissionError(
                f"member {info.name!r} is larger than the {_mib(cap)} per-member cap; leave it out or make it smaller"
            )
        if size > room:
            raise SubmissionError(
                "the archive's members add up to more than the total limit once uncompressed; pack less"
            )
        h.update(chunk)
        out.write(chunk)
    return h.hexdigest(), size


def _check_manifest(dest: Path, files: dict[str, tuple[str, int]]) -> Manifest:
    if MANIFEST_NAME not in files:
        raise SubmissionError(f"the archive has no {MANIFEST_NAME}; make it with `evl-bench submit`")
    try:
        data = json.loads((dest / MANIFEST_NAME).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SubmissionError(
            f"{MANIFEST_NAME} is not JSON ({e}); make the archive with `evl-bench submit`"
        ) from None
    manifest = parse_manifest(data)
    declared = {m.path: m for m in manifest.members}
    present = {k: v for k, v in files.items() if k != MANIFEST_NAME}
    missing, extra = sorted(set(declared) - set(present)), sorted(set(present) - set(declared))
    if missing:
        raise SubmissionError(
            f"members listed in {MANIFEST_NAME} are missing from the archive: {', '.join(missing[:5])}"
        )
    if extra:
        raise SubmissionError(
            f"the archive holds members {MANIFEST_NAME} does not list: {', '.join(extra[:5])}"
        )
    for p, m in declared.items():
        if present[p] != (m.sha256, m.size):
            raise SubmissionError(
                f"member {p!r} does not match its sha256 / size in {MANIFEST_NAME}; pack it again"
            )
    if code_sha256(manifest.members) != manifest.code_sha256:
        raise SubmissionError(f"code_sha256 in {MANIFEST_NAME} does not match its members; pack it again")
    if manifest.kind == "file" and manifest.entry.partition(":")[0] not in declared:
        raise SubmissionError(f"the entry file {manifest.entry!r} is not a member of the archive")
    if manifest.kind == "wheel" and (len(declared) != 1 or not next(iter(declared)).endswith(".whl")):
        raise SubmissionError("a wheel submission holds exactly one .whl member")
    if manifest.kind == "wheel":
        check_wheel_files(dest / "files" / manifest.members[0].path)
        for r in wheel_requirements(dest / "files" / manifest.members[0].path):
            check_requirement(r)  # pip installs a wheel's own dependencies as it does --requires
    return dataclasses.replace(manifest, root=dest / "files")


#: Files a wheel may not install: path hooks that run or extend ``sys.path`` at every start of the
#: venv's Python (``.pth`` files, ``sitecustomize`` / ``usercustomize``), and files outside its
#: packages (``.data/`` scripts, headers and data, which land anywhere in the venv).
_PATH_HOOKS = re.compile(
    r"(?:[^/]+\.data/(?:purelib|platlib)/)?(?:[^/]+\.pth|(?:site|user)customize(?:\.py|\.pyc|/.*|\..*\.so))"
)
_DATA_OUTSIDE = re.compile(r"[^/]+\.data/(?!purelib/|platlib/).*")


def check_wheel_files(wheel: Path) -> None:
    """SubmissionError (one line) for a wheel that ships a path hook or files outside its packages
    (``_PATH_HOOKS``, ``_DATA_OUTSIDE``), or console / GUI scripts (pip writes them into the venv's
    ``bin/``, beside its ``python``): the host, not the submission, decides what the venv runs and mounts."""
    try:
        with zipfile.ZipFile(wheel) as z:
            names = z.namelist()
            points = [n for n in names if n.count("/") == 1 and n.endswith(".dist-info/entry_points.txt")]
            text = z.read(points[0])[:_HEADER_MEMBER_BYTES].decode("utf-8", "replace") if points else ""
    except (zipfile.BadZipFile, OSError, zlib.error, EOFError) as e:
        raise SubmissionError(
            f"{wheel.name}: not a readable wheel ({e}); build it with `evl-bench submit`"
        ) from None
    for name in names:
        if _PATH_HOOKS.fullmatch(name):
            raise SubmissionError(
                f"{wheel.name}: {name[:80]!r} is a path hook (.pth, sitecustomize, usercustomize); a submission "
                "may not change how Python starts: leave it out of the wheel"
            )
        if _DATA_OUTSIDE.fullmatch(name):
            raise SubmissionError(
                f"{wheel.name}: {name[:80]!r} installs outside the wheel's packages (.data scripts, headers or "
                "data); ship it as package data instead"
            )
    if re.search(r"^\s*\[\s*(console_scripts|gui_scripts)\s*\]", text, re.MULTILINE):
        raise SubmissionError(
            f"{wheel.name}: its entry points declare console or GUI scripts; a submission installs no "
            "commands: drop [project.scripts] from its pyproject.toml"
        )


def wheel_requirements(wheel: Path) -> list[str]:
    """The ``Requires-Dist`` lines of a wheel's METADATA (read with a cap), else SubmissionError."""
    try:
        with zipfile.ZipFile(wheel) as z:
            names = [n for n in z.namelist() if n.count("/") == 1 and n.endswith(".dist-info/METADATA")]
            if len(names) != 1:
                raise SubmissionError(f"{wheel.name}: a wheel needs exactly one .dist-info/METADATA")
            with z.open(names[0]) as f:
                data = f.read(_HEADER_MEMBER_BYTES + 1)
    except (zipfile.BadZipFile, OSError, zlib.error, EOFError) as e:
        raise SubmissionError(
            f"{wheel.name}: not a readable wheel ({e}); build it with `evl-bench submit`"
        ) from None
    if len(data) > _HEADER_MEMBER_BYTES:
        raise SubmissionError(f"{wheel.name}: its METADATA is over {_HEADER_MEMBER_BYTES} bytes")
    text = data.decode("utf-8", errors="replace")
    head = text.split("\n\n", 1)[0]  # the headers; the long description follows a blank line
    return [
        line.split(":", 1)[1].strip()
        for line in head.splitlines()
        if line.lower().startswith("requires-dist:")
    ]


def parse_manifest(data: Any) -> Manifest:
    """The Manifest that ``submission.json``'s data declares (exact types), else SubmissionError."""
    keys = {"format", "name", "version", "kind", "entry", "requires", "members", "code_sha256"}
    if not isinstance(data, dict) or set(data) != keys:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise SubmissionError(f"{MANIFEST_NAME} must have exactly the keys {sorted(keys)}, got {got}")
    if data["format"] != FORMAT_VERSION or type(data["format"]) is not int:
        raise SubmissionError(
            f"{MANIFEST_NAME} format {data['format']!r} is not {FORMAT_VERSION}; pack it with this evl-bench"
        )
    strings = ("name", "version", "kind", "entry", "code_sha256")
    if not all(isinstance(data[k], str) for k in strings):
        raise SubmissionError(f"{MANIFEST_NAME}: {', '.join(strings)} must be strings")
    check_name_version(data["name"], data["version"])
    if data["kind"] not in KINDS:
        raise SubmissionError(f"{MANIFEST_NAME}: kind {data['kind']!r} is not one of {', '.join(KINDS)}")
    entry = data["entry"]
    file_entry = re.fullmatch(r"[^:]+\.py(:[A-Za-z_][A-Za-z0-9_]*)?", entry)
    if (data["kind"] == "file" and not file_entry) or (
        data["kind"] == "wheel" and not _ENTRY.fullmatch(entry)
    ):
        raise SubmissionError(f"{MANIFEST_NAME}: entry {entry!r} does not fit kind {data['kind']!r}")
    if not isinstance(data["requires"], list) or not all(isinstance(r, str) for r in data["requires"]):
        raise SubmissionError(f"{MANIFEST_NAME}: requires must be a list of strings")
    members = []
    for m in data["members"] if isinstance(data["members"], list) else [None]:
        if not (isinstance(m, dict) and set(m) == {"path", "sha256", "size"} and isinstance(m["path"], str)
                and isinstance(m["sha256"], str) and re.fullmatch(r"[0-9a-f]{64}", m["sha256"])
                and type(m["size"]) is int and m["size"] >= 0):  # fmt: skip
            raise SubmissionError(
                f"{MANIFEST_NAME}: every member must be {{path, sha256 (64 hex), size}}, got {m!r}"[:200]
            )
        members.append(Member(check_member_path(m["path"]), m["sha256"], m["size"]))
    if not re.fullmatch(r"[0-9a-f]{64}", data["code_sha256"]):
        raise SubmissionError(f"{MANIFEST_NAME}: code_sha256 must be 64 hex digits")
    requires = tuple(check_requirement(r) for r in data["requires"])
    return Manifest(
        data["name"], data["version"], data["kind"], entry, requires, tuple(members), data["code_sha256"]
    )


# --------------------------------------------------------------------------------------------- install


def install(
    manifest: Manifest, dest_dir: str | os.PathLike[str], host_python: str = sys.executable
) -> InstalledAgent:
    """Install an opened submission into a fresh venv ``dest_dir/venv`` whose packages fall back on the
    host's (evl-bench, torch, numpy come from there); its declared requirements (and a wheel's) come
    from the package index unless the host already satisfies them."""
    if manifest.root is None:
        raise SubmissionError("open the submission first (open_submission gives its manifest with its files)")
    wheel_reqs = (
        wheel_requirements(manifest.root / manifest.members[0].path) if manifest.kind == "wheel" else []
    )
    for r in (*manifest.requires, *wheel_reqs):  # a Manifest made by hand, not opened: checked here too
        check_requirement(r)
    if manifest.kind == "wheel":
        check_wheel_files(manifest.root / manifest.members[0].path)
    venv = Path(dest_dir).resolve() / "venv"
    if venv.exists():
        raise SubmissionError(f"{venv} exists; install into a new folder")
    _run([host_python, "-m", "venv", "--without-pip", str(venv)], "making a virtual environment")
    python = venv / "bin" / "python"
    site = Path(
        _run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], "asking the venv"
        ).strip()
    )
    paths = host_paths(host_python)
    (site / HOST_PTH).write_text("".join(p + "\n" for p in paths))  # what the venv imports from the host
    (venv.parent / HOST_BINDS).write_text(json.dumps(paths))  # what the sandbox binds: outside the venv
    packages = [*manifest.requires]
    if manifest.kind == "wheel":
        packages.append(str(manifest.root / manifest.members[0].path))
        spec = manifest.entry
    else:
        shutil.copytree(manifest.root, venv / "agent")
        file, sep, cls = manifest.entry.partition(":")
        spec = str(venv / "agent" / file) + (f":{cls}" if sep else "")
    if packages:
        # --only-binary: pip never builds an sdist here (that would run its setup.py on the host,
        # outside the sandbox); installing a wheel runs none of its code.
        cmd = [host_python, "-m", "pip", "--python", str(python), "install", "--no-input",
               "--disable-pip-version-check", "--only-binary=:all:", "-q", *packages]  # fmt: skip
        _run(cmd, f"installing {', '.join(manifest.requires) or 'the wheel'}")
    identity = {
        "name": manifest.name,
        "version": manifest.version,
        "sha256": "sha256:" + manifest.code_sha256,
        "source": "submission",
    }
    return InstalledAgent(python=str(python), agent_spec=spec, venv=str(venv), identity=identity)


def host_paths(host_python: str = sys.executable) -> list[str]:
    """The folder holding the host's evl_bench (an editable install is not on site-packages) and the
    host's site-packages folders: what a submission's venv falls back on, in this order."""
    code = (
        "import json, site, pathlib, evl_bench; "
        "print(json.dumps([str(pathlib.Path(evl_bench.__file__).resolve().parents[1]), *site.getsitepackages()]))"
    )
    paths: list[str] = json.loads(_run([host_python, "-c", code], "asking the host python"))
    return list(dict.fromkeys(paths))


def _run(cmd: list[str], what: str) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise SubmissionError(f"{what} failed: {tail}")
    return done.stdout


# ---------------------------------------------------------------------------------------------- ledger


def ledger_path(results_dir: str | os.PathLike[str], round_id: str) -> Path:
    """``<results>/challenges/<round_id>/submissions.jsonl``: one line per evaluated submission."""
    return Path(results_dir) / "challenges" / round_id / "submissions.jsonl"


def _ledger_entries(lines: Iterable[str]) -> list[dict[str, Any]]:
    return [json.loads(line) for line in lines if line.strip()]


def _same_name(entry: dict[str, Any], name: str) -> bool:
    """Names count as one whatever their case (``Rotate`` is ``rotate``'s submission too)."""
    return str(entry.get("name", "")).casefold() == name.casefold()


def used_counts(entries: Iterable[dict[str, Any]], name: str, sha256: str | None = None) -> tuple[int, int]:
    """(submissions under ``name``, submissions of the code ``sha256``) among ledger ``entries``."""
    entries = list(entries)
    by_name = sum(1 for e in entries if _same_name(e, name))
    by_code = sum(1 for e in entries if sha256 is not None and e.get("sha256") == sha256)
    return by_name, by_code


def submissions_used(ledger: str | os.PathLike[str], name: str) -> int:
    """How many submissions of agent ``name`` the ledger holds (names compared without case)."""
    path = Path(ledger)
    if not path.exists():
        return 0
    with path.open() as f:
        return used_counts(_ledger_entries(f), name)[0]


def last_submission(ledger: str | os.PathLike[str], name: str) -> dict[str, Any] | None:
    """The ledger's last entry of agent ``name`` (None if it has none)."""
    path = Path(ledger)
    if not path.exists():
        return None
    entries = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return next((e for e in reversed(entries) if e.get("name") == name), None)


def record_submission(
    ledger: str | os.PathLike[str], round_id: str, manifest: Manifest, limit: int
) -> dict[str, Any]:
    """Append one line for ``manifest`` to the round's ledger; SubmissionError once agent
    ``manifest.name`` (in any case) or its code (``code_sha256``, under any name) has used its ``limit``
    submissions for the round (counted under a file lock)."""
    check_name_version(manifest.name, manifest.version)  # a Manifest made by hand, not opened
    path = Path(ledger)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        f.seek(0)
        sha256 = "sha256:" + manifest.code_sha256
        used, same_code = used_counts(_ledger_entries(f), manifest.name, sha256)
        if used >= limit:
            raise SubmissionError(
                f"agent {manifest.name!r} has used its {limit} submissions for round {round_id}; the limit is per agent and round"
            )
        if same_code >= limit:
            raise SubmissionError(
                f"this code ({manifest.code_sha256[:12]}...) has used its {limit} submissions for round "
                f"{round_id} under any name; the limit is per code and round too"
            )
        entry = {
            "round": round_id, "name": manifest.name, "version": manifest.version,
            "sha256": sha256, "n": used + 1,
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }  # fmt: skip
        f.write(json.dumps(entry, sort_keys=True) + "\n")
    return entry

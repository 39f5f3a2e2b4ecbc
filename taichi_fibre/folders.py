"""Results folders: the tool touches only what it wrote, one writer at a time.

Every folder a command writes carries ``fibre-manifest.json``: the command,
the fingerprint of its resolved inputs (and those inputs, to say what
differs), the files it wrote and its state (``complete`` or ``partial``).
The rules, checked before any computation:

- ``--out`` may not be, or contain, the current folder or an input file;
- a non-empty folder without a manifest is never written into, whatever the flags;
- ``--force`` replaces only the files its manifest lists; any other file stays;
- ``--resume`` continues only a folder whose manifest has the same command,
  fingerprint and package version;
- one command writes a folder at a time: ``.fibre.lock`` holds an exclusive
  ``flock`` and the owner's pid; the kernel releases it when the owner dies,
  so a lock left by ``kill -9`` is taken over (and said so);
- new files are written into ``.fibre-staging-<pid>/`` inside the folder and
  renamed into place only when all are written; a failure leaves the older
  results as they were, and staging left by a killed command is removed by
  the next command on that folder. While the files are renamed the manifest
  says ``writing`` and lists old and new files, so a command killed then
  leaves a folder that ``--force`` can replace whole;
- a file is never written through a symbolic link, and a checkpoint is
  used only if it has the checksum recorded when it was written.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import socket
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

from . import __version__, signals
from .errors import FibreError, Interrupted, WriteError

MANIFEST = "fibre-manifest.json"
LOCK = ".fibre.lock"
STAGING = ".fibre-staging-"
_STAGED = re.compile(r"\.fibre-staging-(\d+)(\..+\.tmp)?")  # a staging folder, or a file's temporary copy
_LOCK_TEXT = re.compile(r"(\d+ \S+ \S+\n?)?")  # what fibre writes into its lock file
TOOL = "taichi-fibre"
STATES = ("complete", "partial", "writing")


def fingerprint(inputs: dict[str, Any]) -> str:
    """A short hash of the resolved inputs of a command (canonical JSON)."""
    text = json.dumps(inputs, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _flat(doc: Any, prefix: str = "") -> dict[str, Any]:
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) and doc else None
    if items is None:
        return {prefix: doc}
    out: dict[str, Any] = {}
    for k, v in items:
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def differences(saved: dict[str, Any], now: dict[str, Any], most: int = 3) -> list[str]:
    """'path (saved X, now Y)' for the dotted paths where two input documents differ."""
    a, b = _flat(saved), _flat(now)
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    out = [f"{k} (saved {_short(a.get(k))}, now {_short(b.get(k))})" for k in keys[:most]]
    if len(keys) > most:
        out.append(f"and {len(keys) - most} more")
    return out


def read_json(path: Path, remedy: str) -> Any:
    """A JSON file read whole; if it cannot be, a FibreError naming the file and why, then ``remedy``."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        why = f"not JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
    except UnicodeDecodeError:
        why = "not a text (UTF-8) file"
    except (OSError, ValueError, RecursionError) as exc:  # unreadable, nested too deeply, a number too long
        why = f"cannot be read ({exc.__class__.__name__})"
    raise FibreError(f"{path}: {why}; {remedy}")


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of ``folder``, checked; None if there is none."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    doc = read_json(path, "not a manifest fibre can read: the folder is left as it is, choose another --out")
    bad = None
    if not isinstance(doc, dict) or doc.get("tool") != TOOL:
        bad = "tool"
    elif not isinstance(doc.get("command"), str):
        bad = "command"
    elif doc.get("state") not in STATES:
        bad = "state"
    elif not isinstance(doc.get("files"), list) or not all(_safe_relative(f) for f in doc["files"]):
        bad = "files"
    elif not isinstance(doc.get("inputs"), dict) or not isinstance(doc.get("fingerprint"), str):
        bad = "inputs"
    elif not isinstance(doc.get("checksums", {}), dict) or not all(
            isinstance(v, list) and all(isinstance(x, str) for x in v) for v in doc.get("checksums", {}).values()):
        bad = "checksums"
    if bad:
        raise FibreError(f"{path}: {bad}: not a manifest written by fibre; the folder is left as it is, "
                         f"choose another --out")
    return doc


def _safe_relative(name: Any) -> bool:
    if not isinstance(name, str) or not name or name.startswith("/") or "\\" in name or "\0" in name:
        return False
    parts = name.split("/")
    return all(p not in ("", ".", "..") for p in parts) and name not in (MANIFEST, LOCK) \
        and not _STAGED.fullmatch(parts[0])


def _own_lock(path: Path) -> bool:
    """Whether ``path`` is a lock file as fibre writes it (not a user's file of that name)."""
    try:
        return path.is_file() and not path.is_symlink() and path.stat().st_size < 400 and \
            _LOCK_TEXT.fullmatch(path.read_text(errors="replace")) is not None
    except OSError:
        return False


def _lock_owner(folder: Path) -> str | None:
    """The pid written in ``folder``'s lock file by the last command that held it, if any."""
    lock = folder / LOCK
    if not _own_lock(lock):
        return None
    words = lock.read_text(errors="replace").split()
    return words[0] if words else None


def _staged_by(name: str, pid: str | None) -> bool:
    """Whether ``name`` is the staging (or a temporary file) of the fibre command with ``pid``."""
    m = _STAGED.fullmatch(name)
    return m is not None and pid is not None and m.group(1) == pid


def _contents(folder: Path) -> list[str]:
    """Entries of ``folder`` other than the tool's own lock and the staging of its last holder."""
    if not folder.is_dir():
        return []
    owner = _lock_owner(folder)
    return sorted(e.name for e in folder.iterdir()
                  if not (e.name == LOCK and _own_lock(e)) and not _staged_by(e.name, owner))


@dataclass
class Folder:
    """A results folder checked for a command; ``lock()`` before writing."""

    path: Path
    command: str
    inputs: dict[str, Any]
    previous: dict[str, Any] | None
    force: bool
    resume: bool
    notices: list[str] = field(default_factory=list)
    _fd: int | None = None
    _made: list[Path] = field(default_factory=list)
    _defer: ExitStack | None = None

    @property
    def fingerprint(self) -> str:
        return fingerprint({"command": self.command, "version": __version__, "inputs": self.inputs})

    @property
    def files(self) -> list[str]:
        """The files the folder's manifest lists (once a command has written: every file it wrote)."""
        return list(self.previous["files"]) if self.previous else []

    @property
    def resuming(self) -> bool:
        """Whether saved work in this folder is to be continued."""
        return self.resume and self.previous is not None

    def saved(self, name: str) -> Path | None:
        """A file of the previous run (listed in its manifest), for --resume; None if absent.

        A file whose checksum the manifest records (a checkpoint) must still have it.
        """
        if not self.resuming or name not in self.previous["files"]:
            return None
        path = self.path / name
        if not path.is_file() or path.is_symlink():
            return None
        expected = self.previous.get("checksums", {}).get(name)
        if expected is not None and _sha256(path.read_bytes()) not in expected:
            raise FibreError(f"{path}: does not match the checksum fibre recorded when it wrote it; "
                             f"it cannot be resumed from, use --force to start again")
        return path

    # ------------------------------------------------------------------ lock
    @contextmanager
    def locked(self) -> Iterator["Folder"]:
        """Create the folder, hold its lock, clean a killed command's staging; undo on the way out."""
        self._lock()
        try:
            yield self
        finally:
            self._unlock()

    def _lock(self) -> None:
        import fcntl

        lock = self.path / LOCK
        try:
            missing = [p for p in [self.path, *self.path.parents] if not p.exists()]
            self.path.mkdir(parents=True, exist_ok=True)
            self._made = missing
            if (lock.exists() or lock.is_symlink()) and not _own_lock(lock):
                raise FibreError(f"{lock}: is not a lock file of fibre; the folder is left as it is, "
                                 f"choose another --out")
            for _ in range(10):
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    owner = os.read(fd, 200).decode(errors="replace").split()
                    os.close(fd)
                    pid = f" (pid {owner[0]})" if owner else ""
                    raise FibreError(f"{self.path}: another fibre command{pid} is writing this folder; "
                                     f"wait for it to finish or choose another --out") from None
                try:
                    same = os.fstat(fd).st_ino == os.stat(lock).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    break
                os.close(fd)  # the file was removed by its last owner in between: take the new one
            else:
                raise FibreError(f"{self.path}: could not take the folder's lock")
            self._fd = fd
            before = os.read(fd, 200).decode(errors="replace").split()
            dead = before[0] if before and before[0] != str(os.getpid()) else None
            if before and before[0] != str(os.getpid()):
                self.notices.append(f"took over the lock of fibre (pid {before[0]}), which ended without releasing it")
            os.lseek(fd, 0, os.SEEK_SET)
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {socket.gethostname()} {time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode())
            # another command may have written here between check() and now: decide again on what is there
            fresh = read_manifest(self.path)
            if fresh != self.previous:
                _decide(self.path, self.command, self.inputs, fresh, self.force, self.resume)
                self.previous = fresh
            for stale in sorted(e for e in self.path.iterdir() if _staged_by(e.name, dead)):
                if stale.is_dir() and not stale.is_symlink():
                    shutil.rmtree(stale, ignore_errors=True)
                else:
                    stale.unlink()
                self.notices.append(f"removed {stale.name}, left by an interrupted fibre command")
        except BaseException as exc:
            self._unlock()
            if isinstance(exc, OSError):
                raise FibreError(f"{self.path}: cannot write the results folder: {exc.strerror}") from None
            raise

    def _unlock(self) -> None:
        if self._fd is not None:
            try:
                os.unlink(self.path / LOCK)
            except OSError:
                pass
            os.close(self._fd)
            self._fd = None
        self._remove_made()

    def _remove_made(self) -> None:
        """Remove the folders this command created, if it left them empty."""
        for p in self._made:
            try:
                p.rmdir()
            except OSError:
                break
        self._made = []

    # ----------------------------------------------------------------- write
    @contextmanager
    def staging(self, state: str = "complete", protect: bool = True) -> Iterator[Path]:
        """A folder to write the results into; on success they replace the previous ones.

        Failure while writing (an exception, a full disk, Ctrl-C) removes the
        staging and leaves the folder as it was. With ``protect`` (or from
        ``finishing()`` on) SIGINT and SIGTERM wait until the results are in
        place, and then end the command with the results kept.
        """
        assert self._fd is not None, "lock the folder first"
        tmp = self.path / f"{STAGING}{os.getpid()}"
        self._defer = ExitStack()
        committed = made = False
        try:
            tmp.mkdir()  # fails on anything already there: nothing of it is removed below
            made = True
            with self._defer:
                if protect:
                    self.finishing()
                yield tmp
                self._commit(tmp, state)
                committed = True
        except KeyboardInterrupt:
            if committed:
                undrawn = signals.skipped()
                raise Interrupted(message=f"interrupted; the results were written first: {self.path}/"
                                          + (f" (not drawn: {', '.join(undrawn)})" if undrawn else "")) from None
            raise
        except OSError as exc:
            raise WriteError(f"{exc.filename or self.path}: cannot write the results: "
                             f"{exc.strerror or exc}; the folder's earlier contents are kept") from None
        finally:
            if made:
                shutil.rmtree(tmp, ignore_errors=True)

    def finishing(self) -> None:
        """Inside ``staging``: from here until the results are in place, SIGINT and SIGTERM wait."""
        self._defer.enter_context(signals.deferred())

    def _commit(self, tmp: Path, state: str) -> None:
        new = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file() or p.is_symlink())
        old = set(self.previous["files"]) if self.previous else set()
        for name in new:
            self._check_target(name, old)
        # from here until the final manifest the folder may hold old and new files: list them all
        self._manifest("writing", sorted(old | set(new)))
        try:
            for name in new:
                (self.path / name).parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp / name, self.path / name)
            self._remove_listed(old - set(new))
            self._manifest(state, new)
        except OSError as exc:
            raise WriteError(f"{exc.filename or self.path}: cannot write the results: {exc.strerror or exc}; "
                             f"the folder holds part of them (marked 'writing'): use --force to replace "
                             f"them") from None

    def _remove_listed(self, names: set[str]) -> None:
        """Delete files the manifest lists (fibre's own), never through a link; empty folders go too."""
        for name in sorted(names):
            target = self.path / name
            if self._no_link(target.parent) and (target.is_file() or target.is_symlink()):
                target.unlink()
                _prune(target.parent, self.path)

    def _no_link(self, folder: Path) -> bool:
        """Whether no folder below this results folder, down to ``folder`` (a path inside it), is a link."""
        while folder != self.path:
            if folder.is_symlink():
                return False
            folder = folder.parent
        return True

    def _check_target(self, name: str, old: set[str]) -> None:
        """Refuse to write ``name`` through a symbolic link or over a file fibre did not write."""
        target = self.path / name
        if not self._no_link(target.parent):
            raise WriteError(f"{target.parent}: is (or lies under) a symbolic link; nothing is written through "
                             f"it; the folder's earlier contents are kept")
        if name not in old and os.path.lexists(target):
            raise WriteError(f"{target}: exists and was not written by fibre; not replaced (move it away "
                             f"and run again); the folder's earlier contents are kept")

    def keep(self, name: str, data: bytes) -> None:
        """Write one file of unfinished work (a checkpoint) in place, its checksum in the manifest,
        the folder marked partial."""
        assert self._fd is not None, "lock the folder first"
        old = set(self.previous["files"]) if self.previous else set()
        try:
            if self.previous and self.previous.get("fingerprint") != self.fingerprint:
                # --force over another run's results: they are replaced now, so that none is ever
                # listed under this run's inputs (the new run's own come at its end)
                self._check_target(name, old)
                self._manifest("writing", sorted(old))
                self._remove_listed(old - {name})
                self._manifest("partial", sorted(old & {name}))
                old = old & {name}
            self._check_target(name, old)
            # the file on disk until the rename below may still be the one before: both are fibre's
            before = (self.previous or {}).get("checksums", {}).get(name, [])[:1]
            sums = {**(self.previous or {}).get("checksums", {}), name: [_sha256(data), *before]}
            self._manifest("partial", sorted(old | {name}), sums)  # first: a file it lists may be missing, never unlisted
            write_bytes(self.path / name, data, self.path / f"{STAGING}{os.getpid()}.{name}.tmp")
        except OSError as exc:
            raise WriteError(f"{exc.filename or self.path}: cannot write: {exc.strerror or exc}") from None

    def _manifest(self, state: str, files: list[str], checksums: dict[str, list[str]] | None = None) -> None:
        sums = {k: v for k, v in (checksums or {}).items() if k in files}
        self.previous = {"tool": TOOL, "version": __version__, "command": self.command, "state": state,
                         "fingerprint": self.fingerprint, "inputs": self.inputs, "files": files,
                         **({"checksums": sums} if sums else {}),
                         "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        write_bytes(self.path / MANIFEST, (json.dumps(self.previous, indent=1, default=str) + "\n").encode(),
                    self.path / f"{STAGING}{os.getpid()}.{MANIFEST}.tmp")
        self._made = []  # the folder holds results now: keep it


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _prune(folder: Path, root: Path) -> None:
    """Remove ``folder`` and its parents up to ``root`` while they are empty."""
    while folder != root and root in folder.parents:
        try:
            folder.rmdir()
        except OSError:
            return
        folder = folder.parent


def check(out: Path | str, command: str, inputs: dict[str, Any], *, force: bool = False, resume: bool = False,
          input_files: Sequence[Path | str] = ()) -> Folder:
    """Every refusal that needs no writing, before any work; the folder is not touched."""
    out = Path(out)
    if force and resume:
        raise FibreError("--force and --resume: choose one (replace the results, or complete them)")
    try:
        where = out.resolve()
        cwd = Path.cwd().resolve()
        if _inside(cwd, where):
            raise FibreError(f"--out {out}: is the current folder or contains it; choose a results folder "
                             f"such as results/<name>")
        for f in input_files:
            if f is not None and _inside(Path(f).resolve(), where):
                raise FibreError(f"--out {out}: contains the input file {f}; choose another results folder")
        if out.exists() and not out.is_dir():
            raise FibreError(f"--out {out}: exists and is not a folder")
        previous = read_manifest(out) if out.is_dir() else None
        _decide(out, command, inputs, previous, force, resume)
    except OSError as exc:
        raise FibreError(f"--out {out}: cannot be used: {exc.strerror or exc}") from None
    return Folder(out, command, inputs, previous, force, resume)


def _decide(out: Path, command: str, inputs: dict[str, Any], previous: dict[str, Any] | None, force: bool,
            resume: bool) -> None:
    """The rules for writing into ``out`` as it is (see the module's doc); raise to refuse."""
    if previous is None:
        if _contents(out):
            raise FibreError(f"{out}: is not empty and holds no {MANIFEST}, so fibre did not write it; nothing "
                             f"there is touched: choose another --out")
        return
    state, what = previous["state"], f"'fibre {previous['command']}'"
    if resume:
        if state == "writing":
            raise FibreError(f"{out}: {what} was stopped while putting its results in place; they cannot be "
                             f"resumed: use --force to replace them")
        if previous["command"] != command:
            raise FibreError(f"{out}: cannot resume: it holds the results of {what}, not 'fibre {command}'")
        if previous["fingerprint"] != Folder(out, command, inputs, None, False, True).fingerprint:
            diff = differences(previous.get("inputs", {}), inputs)
            if previous.get("version") != __version__:
                diff.insert(0, f"package version (saved {previous.get('version')}, now {__version__})")
            raise FibreError(f"{out}: cannot resume: the inputs differ from the saved run: "
                             f"{'; '.join(diff) or 'fingerprint'}; use --force to replace it")
    elif not force:
        hint = {"complete": f"the results of an earlier {what}; use --force to replace them (only the files "
                            f"fibre wrote there)",
                "partial": f"an unfinished {what}; use --resume to complete it or --force to replace it",
                "writing": f"the part-written results of {what}, stopped while putting them in place; use "
                           f"--force to replace them"}[state]
        raise FibreError(f"{out}: holds {hint}")


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename, mode per the umask."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: Path, data: bytes, tmp: Path | None = None) -> None:
    """Write ``data`` to ``path`` through ``tmp`` (default: a hidden name beside it) and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp or path.with_name(f".{path.name}.{os.getpid()}.tmp")
    made = False  # whether ``tmp`` is this call's: a signal cannot come between its making and this knowing it
    try:
        with signals.deferred():
            # a new file (never a user's), mode per umask
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            made = True
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if made:
            tmp.unlink(missing_ok=True)
        raise


def check_writable(path: Path) -> None:
    """Refuse (exit 2) a file's folder that cannot be written, before any work."""
    folder = Path(path).parent
    probe = next((p for p in [folder, *folder.parents] if p.exists()), None)
    if probe is None or not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise FibreError(f"{path}: cannot be written ({probe} is not a writable folder)")

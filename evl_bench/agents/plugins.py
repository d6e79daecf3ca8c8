"""Finding agents: by entry-point name, by ``module:Class``, or by a path to a Python file.

- ``random``: an entry point in the group ``evl_bench.agents`` (how installed packages offer agents:
  ``[project.entry-points."evl_bench.agents"] my-agent = "my_pkg.agent:MyAgent"``).
- ``my_pkg.agent:MyAgent``: any importable module and an attribute of it.
- ``path/to/agent.py`` or ``path/to/agent.py:MyAgent``: a file; without ``:Class`` the file must define
  exactly one agent class. The file's folder is put on ``sys.path`` so that it can import its siblings.

The attribute is a class (or any zero-argument callable) that returns an agent.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib.metadata
import importlib.util
import inspect
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evl_bench.agents.base import Agent, agent_problems, validate_agent
from evl_bench.loader import LoadError, import_module, split_ref, traceback_tail

GROUP = "evl_bench.agents"

#: An agent that cannot be found or loaded; the message says what to do.
PluginError = LoadError


@dataclass(frozen=True)
class AgentRef:
    """Where an agent comes from. ``spec`` is what the user typed; ``target`` is what loads it
    (an absolute path for files, so that it loads the same from any working directory)."""

    kind: str  # "entry-point" | "module" | "file"
    spec: str
    target: str
    attr: str | None = None


@dataclass(frozen=True)
class AgentEntry:
    """An installed agent (one entry point)."""

    name: str
    value: str
    distribution: str | None


def resolve(spec: str) -> AgentRef:
    """Decide how ``spec`` is to be loaded (without importing anything)."""
    if not spec or not spec.strip():
        raise PluginError(
            "empty agent reference; give an installed agent name, module:Class or path/to/file.py"
        )
    if ".py:" in spec or spec.endswith(".py"):
        stem, _, attr = spec.rpartition(".py:") if ".py:" in spec else (spec, "", "")
        path = Path(stem + ".py" if attr else stem)
        if not path.is_file():
            raise PluginError(f"agent file {str(path)!r} does not exist")
        return AgentRef("file", spec, str(path.resolve()), attr or None)
    if ":" in spec:
        try:
            module, attr = split_ref(spec)
        except LoadError:
            raise PluginError(f"agent reference {spec!r} must look like 'package.module:ClassName'") from None
        return AgentRef("module", spec, module, attr)
    return AgentRef("entry-point", spec, spec)


def list_agents() -> list[AgentEntry]:
    """The agents installed through the ``evl_bench.agents`` entry-point group, sorted by name."""
    seen: dict[str, AgentEntry] = {}
    for ep in importlib.metadata.entry_points(group=GROUP):
        dist = getattr(ep, "dist", None)
        seen.setdefault(ep.name, AgentEntry(ep.name, ep.value, dist.name if dist is not None else None))
    return sorted(seen.values(), key=lambda e: e.name)


def load_factory(ref: AgentRef | str) -> Any:
    """Import what ``ref`` names and return the class / callable that makes the agent."""
    ref = resolve(ref) if isinstance(ref, str) else ref
    if ref.kind == "entry-point":
        entries = {e.name: e for e in list_agents()}
        if ref.target not in entries:
            known = ", ".join(entries) or "none"
            close = difflib.get_close_matches(ref.target, entries, n=1)
            guess = f"did you mean {close[0]!r}? Or " if close else ""
            raise PluginError(
                f"no installed agent named {ref.target!r} (installed: {known}); {guess}"
                "give an entry-point name, package.module:ClassName or path/to/agent.py"
            )
        what = f"agent {ref.target!r} (entry point {entries[ref.target].value})"
        module_name, attr = split_ref(entries[ref.target].value)
        return _get_attr(import_module(module_name, what), attr, ref.spec)
    if ref.kind == "module":
        return _get_attr(import_module(ref.target, f"agent {ref.spec!r}"), ref.attr, ref.spec)
    module = _import_file(Path(ref.target))
    if ref.attr:
        return _get_attr(module, ref.attr, ref.spec)
    return _single_agent_class(module, ref.spec)


def load_agent(ref: AgentRef | str) -> Agent:
    """Load, construct and validate the agent that ``ref`` names."""
    factory = load_factory(ref)
    spec = ref if isinstance(ref, str) else ref.spec
    try:
        agent = factory()
    except Exception as e:
        raise PluginError(f"constructing agent {spec!r} failed:\n{traceback_tail(e)}") from e
    validate_agent(agent)
    return agent


def _import_file(path: Path) -> Any:
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    name = f"evl_bench_plugin_{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"cannot load {str(path)!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        del sys.modules[name]
        raise PluginError(f"importing agent file {str(path)!r} failed:\n{traceback_tail(e)}") from e
    return module


def _get_attr(module: Any, attr: str | None, spec: str) -> Any:
    obj = getattr(module, attr, None) if attr else None
    if obj is None:
        defined = ", ".join(_classes(module)) or "no classes"
        raise PluginError(
            f"agent {spec!r}: module {module.__name__!r} has no attribute {attr!r} (it defines: {defined})"
        )
    if not callable(obj):
        raise PluginError(
            f"agent {spec!r}: {attr!r} is a {type(obj).__name__}, expected a class or factory function"
        )
    return obj


def _classes(module: Any) -> list[str]:
    return [n for n, c in vars(module).items() if inspect.isclass(c) and c.__module__ == module.__name__]


def _single_agent_class(module: Any, spec: str) -> Any:
    names = _classes(module)
    agents = [n for n in names if not agent_problems(getattr(module, n))]
    if len(agents) == 1:
        return getattr(module, agents[0])
    if not agents:
        raise PluginError(
            f"agent file {spec!r} defines no agent class (classes: {', '.join(names) or 'none'}); "
            "an agent class has name, privileged, deterministic, reset() and act() — see docs/writing-an-agent.md"
        )
    raise PluginError(
        f"agent file {spec!r} defines several agent classes ({', '.join(agents)}); pick one with {spec}:ClassName"
    )


def _sha256_files(files: list[tuple[str, Path]], entry: str) -> str:
    """sha256 over ``"<name> <sha256 of its bytes>"`` lines, sorted by name, and the line ``entry
    <what loads the agent>``: agents of one package (the five baselines) are different code."""
    lines = sorted(f"{name} {hashlib.sha256(p.read_bytes()).hexdigest()}" for name, p in files)
    return "sha256:" + hashlib.sha256("\n".join([*lines, f"entry {entry}"]).encode()).hexdigest()


def _package_files(module_name: str) -> list[tuple[str, Path]]:
    """The source files of the top-level package (or the module file) that ``module_name`` is in."""
    spec = importlib.util.find_spec(module_name.split(".")[0])
    if spec is None:
        return []
    if spec.submodule_search_locations:
        root = Path(next(iter(spec.submodule_search_locations)))
        return [(p.relative_to(root.parent).as_posix(), p) for p in sorted(root.rglob("*.py"))]
    return [(Path(spec.origin).name, Path(spec.origin))] if spec.origin else []


def code_identity(ref: AgentRef | str, name: str) -> dict[str, str]:
    """What a record says about the agent's code: ``name``, ``version``, ``sha256`` and ``source``.

    A file agent: the file's sha256 (version "file"). An entry point of an installed distribution:
    its files as the distribution's RECORD lists them (its metadata and byte code left out; source
    "distribution", its version); an editable install lists no source files, so the source files of the agent's top-level package are
    hashed instead (source "module"). A ``module:Class``: that package's source files. Every hash
    also covers what loads the agent (the entry point's ``module:attr``, the file's class), so two
    agents of one package never share an identity."""
    ref = resolve(ref) if isinstance(ref, str) else ref
    if ref.kind == "file":
        path = Path(ref.target)
        return {
            "name": name,
            "version": "file",
            "sha256": _sha256_files([(path.name, path)], f"{path.name}:{ref.attr or ''}"),
            "source": "file",
        }
    module, version, files = ref.target, "unknown", []
    entry_value = f"{ref.target}:{ref.attr or ''}"
    if ref.kind == "entry-point":
        entry = next((e for e in list_agents() if e.name == ref.target), None)
        if entry is None:
            raise PluginError(f"no installed agent named {ref.target!r}")
        module, entry_value = split_ref(entry.value)[0], entry.value
        if entry.distribution is not None:
            dist = importlib.metadata.distribution(entry.distribution)
            version = dist.version
            for f in dist.files or []:
                p = Path(str(dist.locate_file(f)))
                if f.suffix != ".pyc" and not f.parts[0].endswith(".dist-info") and p.is_file():
                    files.append((f.as_posix(), p))
            if any(name.startswith(module.split(".")[0] + "/") for name, _ in files):
                return {
                    "name": name,
                    "version": version,
                    "sha256": _sha256_files(files, entry_value),
                    "source": "distribution",
                }
    files = _package_files(module)
    if not files:
        raise PluginError(f"cannot find the source of agent {ref.spec!r} to identify it")
    return {"name": name, "version": version, "sha256": _sha256_files(files, entry_value), "source": "module"}

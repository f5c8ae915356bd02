"""A config's own physics: a :class:`~flonon_ti.Physics` class named by file or module.

``physics = "FILE.py:CLASS"`` (a path relative to the config's folder) or
``"MODULE:CLASS"`` (imported with the normal ``sys.path``).  Naming a file
*runs it*: the file or module is imported when the config is read, before any
other check, so a config from elsewhere deserves the trust of a script.

:func:`physics_spec` imports the class, checks it is a subclass of
``fl.Physics``, binds ``[physics_args]`` to its constructor, builds one
instance and checks its laws' signatures, so a bad name or argument is one
:class:`~flonon_ti.config.ConfigError` naming ``physics`` (or
``physics_args``) before anything runs.  The result, a :class:`PhysicsSpec`,
is plain data (path or module, class name, arguments, the source's SHA-256)
that a sweep worker turns back into the instance (:meth:`PhysicsSpec.create`),
once per process, refusing a file that changed since.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib
import importlib.util
import inspect
import json
import os
import re
import sys
from dataclasses import dataclass, field

from .errors import ConfigError, kind_of

__all__ = ["PhysicsSpec", "physics_spec"]


def _config_error(message):
    return ConfigError(message)


_kind = kind_of


@dataclass(frozen=True)
class PhysicsSpec:
    """A Physics class named in a config: plain data that any process can turn into an instance.

    Attributes
    ----------
    text : the config's value, e.g. ``"my_laws.py:SpacingController"``.
    class_name : the class's name (``Outer.Inner`` for a nested class).
    path : absolute path of the ``.py`` file, or None for a module.
    module : the module's name, or None for a file.
    args : the constructor's keyword arguments (``[physics_args]``).
    digest : SHA-256 of the file (of the module's file) when it was parsed.
    """

    text: str
    class_name: str
    path: str | None = None
    module: str | None = None
    args: dict = field(default_factory=dict)
    digest: str = ""

    def create(self):
        """The Physics instance, built once per process and spec (so its kernel compiles once).

        Raises
        ------
        ConfigError
            If the file is gone or changed since the spec was made, or the
            class or its arguments no longer fit.
        """
        key = self._key()
        instance = _INSTANCES.get(key)
        if instance is None:
            cls, digest = _physics_class(self.path or self.module, self.class_name, self.path is not None)
            if self.digest and digest != self.digest:
                where = self.path or self.module
                raise _config_error(f"physics: {where!r} changed since the configuration was read "
                                  "(its results would differ); read the configuration again")
            instance = _INSTANCES[key] = _physics_instance(cls, self.class_name, self.args)
        return instance

    def _key(self):
        return (self.path or self.module, self.class_name, json.dumps(self.args, sort_keys=True, default=str),
                self.digest)

    def record(self) -> str:
        """JSON of what names the class: stored in output files (``physics`` attribute)."""
        return json.dumps({"physics": self.text, "class": self.class_name, "path": self.path,
                           "module": self.module, "args": self.args, "sha256": self.digest}, default=str)



_MODULE_NAME = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_FORMS = '"FILE.py:CLASS" (a path relative to the config file) or "MODULE:CLASS"'
# One instance per (class, arguments, source) and process: each compiles its kernel once.
_INSTANCES: dict = {}


def physics_spec(value, args, folder) -> PhysicsSpec:
    """Check the ``physics`` key and ``[physics_args]``; return the spec (the class is imported here).

    Raises
    ------
    ConfigError
        Naming ``physics`` (or ``physics_args``) on a malformed value, a
        missing file or module, a missing class, a class that is not a
        subclass of fl.Physics, or arguments its constructor does not take.
    """
    if not isinstance(value, str):
        raise _config_error(f"physics has the wrong type: expected a string {_FORMS}, "
                          f"found {_kind(value)} ({value!r})")
    where, sep, class_name = value.strip().rpartition(":")
    if not sep or not where or not class_name:
        raise _config_error(f"physics = {value!r}: expected {_FORMS}")
    if not all(part.isidentifier() for part in class_name.split(".")):
        raise _config_error(f"physics = {value!r}: {class_name!r} is not a class name")
    if not isinstance(args, dict):
        raise _config_error(f"physics_args has the wrong type: expected a table ([physics_args]), "
                          f"found {_kind(args)} ({args!r})")
    is_file = where.endswith(".py")
    if is_file:
        where = os.path.normpath(os.path.join(folder, os.path.expanduser(where)))
    elif not _MODULE_NAME.match(where):
        raise _config_error(f"physics = {value!r}: {where!r} is neither a file ending in .py nor a module name")
    cls, digest = _physics_class(where, class_name, is_file)
    spec = PhysicsSpec(text=value, class_name=class_name, path=where if is_file else None,
                       module=None if is_file else where, args=dict(args), digest=digest)
    if spec._key() not in _INSTANCES:
        # Built here: the arguments fit and the laws check out before anything runs.
        _INSTANCES[spec._key()] = _physics_instance(cls, class_name, args)
    return spec


def _file_digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _import_file(path):
    """Import the file at ``path`` as a module (once per content); return (module, digest)."""
    if not os.path.exists(path):
        raise _config_error(f"physics: file {path!r} does not exist")
    if not os.path.isfile(path):
        raise _config_error(f"physics: {path!r} is not a file")
    try:
        digest = _file_digest(path)
    except OSError as exc:
        raise _config_error(f"physics: file {path!r} cannot be read: {exc}") from None
    stem = re.sub(r"\W", "_", os.path.splitext(os.path.basename(path))[0])
    name = f"flonon_physics_{stem}_{digest[:12]}"
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module          # Taichi reads the laws' source through it
        try:
            spec.loader.exec_module(module)
        except BaseException as exc:
            del sys.modules[name]
            if not isinstance(exc, Exception):
                raise
            raise _config_error(f"physics: file {path!r} cannot be imported: {type(exc).__name__}: {exc}") from None
    return module, digest


def _import_module(name):
    try:
        module = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise _config_error(f"physics: no module named {name!r} (a module must be importable, e.g. on "
                              "PYTHONPATH; a file path must end in .py)") from None
        raise _config_error(f"physics: module {name!r} cannot be imported: ModuleNotFoundError: {exc}") from None
    except Exception as exc:
        raise _config_error(f"physics: module {name!r} cannot be imported: {type(exc).__name__}: {exc}") from None
    source = getattr(module, "__file__", None)
    try:
        digest = _file_digest(source) if source else ""
    except OSError:
        digest = ""
    return module, digest


def _physics_class(where, class_name, is_file):
    """The class named ``class_name`` in the file or module ``where``, and the source's digest."""
    from .physics import Physics
    module, digest = _import_file(where) if is_file else _import_module(where)
    shown = f"file {where!r}" if is_file else f"module {where!r}"
    obj = module
    for part in class_name.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            found = sorted(k for k, v in vars(module).items()
                           if isinstance(v, type) and issubclass(v, Physics) and v.__module__ == module.__name__)
            hint = f" (it defines {', '.join(found)})" if found else " (it defines no subclass of fl.Physics)"
            raise _config_error(f"physics: {shown} has no class {class_name!r}{hint}")
    if not isinstance(obj, type):
        raise _config_error(f"physics: {class_name!r} in {shown} is not a class but {_kind(obj)}")
    if not issubclass(obj, Physics):
        raise _config_error(f"physics: {class_name} in {shown} is not a subclass of fl.Physics")
    return obj, digest


def _physics_instance(cls, class_name, args):
    """``cls(**args)``, its laws checked; ConfigError naming physics_args or physics otherwise."""
    from .physics import check_physics
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        params = signature.parameters.values()
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
            names = [p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                          inspect.Parameter.KEYWORD_ONLY)]
            for key in args:
                if key not in names:
                    close = difflib.get_close_matches(key, names, n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise _config_error(f"physics_args.{key}: {class_name}{signature} has no argument "
                                      f"{key!r}{hint}")
        try:
            signature.bind(**args)
        except TypeError as exc:
            raise _config_error(f"physics_args: {class_name}{signature}: {exc}") from None
    try:
        instance = cls(**args)
    except Exception as exc:
        shown = ", ".join(f"{k}={v!r}" for k, v in args.items())
        raise _config_error(f"physics_args: {class_name}({shown}) failed: {type(exc).__name__}: {exc}") from None
    try:
        check_physics(instance)
    except ValueError as exc:
        raise _config_error(f"physics: {class_name}: {exc}") from None
    return instance

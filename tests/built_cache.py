"""Copies of the suite's built compile cache, for the tests that need a cache of their own
but not a compile from nothing: a copy of the object files alone costs a relink (a few
seconds), a copy of everything costs nothing, where a compile from nothing costs about 50 s
of CPU (docs/testing.md). Only tests/test_cache_faults.py's unwritable-cache test and the
sanitizer build compile from nothing."""
import shutil

from ccdyn_gen.backends.c import build


def built_folders():
    """{name: folder} of the suite's built cache: the object files and the three modules
    (built here if the suite's conftest has not)."""
    paths = build.ensure(list(build.ARTEFACTS))
    folders = {name: path.parent for name, path in paths.items()}
    folders["objects"] = build.objects_artefact().find()
    return folders


def copy_cache(built, destination, names=("objects", *build.ARTEFACTS)):
    """Copy the folders `names` of the built cache `built` ({name: folder}) into
    `destination`, which then is a cache directory (CCDYN_CACHE_DIR) of its own."""
    destination.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copytree(built[name], destination / built[name].name)
    return destination

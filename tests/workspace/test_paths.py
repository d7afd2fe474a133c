import os

import pytest

from pvfx_mcp.workspace import AllowedRoots, PathNotAllowed, safe_output_path


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "allowed"
    (root / "scenes").mkdir(parents=True)
    (root / "scenes" / "plant.ply").write_bytes(b"ply")
    outside = tmp_path / "secret"
    outside.mkdir()
    (outside / "key.ply").write_bytes(b"ply")
    return root, outside


def test_inside_and_outside(tree):
    root, outside = tree
    roots = AllowedRoots.of([root])
    assert roots.check_read(root / "scenes" / "plant.ply") == (root / "scenes" / "plant.ply").resolve()
    with pytest.raises(PathNotAllowed) as err:
        roots.check_read(outside / "key.ply")
    msg = str(err.value)
    assert "outside the allowed roots" in msg and "--allow-root" in msg and "PVFX_ALLOWED_ROOTS" in msg
    assert str(root.resolve()) in msg


def test_dotdot_is_resolved_before_the_check(tree):
    root, outside = tree
    roots = AllowedRoots.of([root])
    with pytest.raises(PathNotAllowed):
        roots.check_read(str(root / "scenes" / ".." / ".." / "secret" / "key.ply"))
    # '..' that stays inside is fine
    assert roots.check_read(str(root / "scenes" / ".." / "scenes" / "plant.ply")).name == "plant.ply"


def test_symlink_escaping_a_root_is_refused(tree):
    root, outside = tree
    (root / "link.ply").symlink_to(outside / "key.ply")
    (root / "linkdir").symlink_to(outside, target_is_directory=True)
    roots = AllowedRoots.of([root])
    with pytest.raises(PathNotAllowed):
        roots.check_read(root / "link.ply")
    with pytest.raises(PathNotAllowed):
        roots.check_read(root / "linkdir" / "key.ply")
    # a prefix that is not a path component does not count: /x/allowed2 is not below /x/allowed
    (root.parent / "allowed2").mkdir()
    with pytest.raises(PathNotAllowed):
        roots.check_read(root.parent / "allowed2" / "a.ply")


def test_relative_paths_resolve_from_cwd(tree, monkeypatch):
    root, outside = tree
    monkeypatch.chdir(root)
    roots = AllowedRoots.of([root])
    assert roots.check_read("scenes/plant.ply") == (root / "scenes" / "plant.ply").resolve()
    with pytest.raises(PathNotAllowed):
        roots.check_read("../secret/key.ply")


def test_configure_env_cli_defaults(tree, monkeypatch, tmp_path):
    root, outside = tree
    ws = tmp_path / "ws"
    monkeypatch.chdir(root)
    default = AllowedRoots.configure(workspace=ws, environ={})
    assert root.resolve() in default.roots and ws.resolve() in default.roots
    env = {"PVFX_ALLOWED_ROOTS": os.pathsep.join([str(outside), ""])}
    configured = AllowedRoots.configure(cli_roots=[tmp_path / "cli"], workspace=ws, environ=env)
    assert configured.roots == (
        (tmp_path / "cli").resolve(),
        outside.resolve(),
        ws.resolve(),
    )
    # explicit roots replace the cwd/home defaults
    assert not configured.allows(root / "scenes" / "plant.ply")
    assert configured.allows(outside / "key.ply")


@pytest.mark.parametrize(
    "name",
    ["/etc/passwd", "../x.mp4", "a/../../x.mp4", "~/x.mp4", "a\\b.mp4", ".hidden.mp4", "a//b.mp4",
     "we ird.mp4", "x;rm.mp4", "", "a/b/c/d.mp4", "C:x.mp4", "x\x00.mp4"],
)
def test_unsafe_output_names(tmp_path, name):
    with pytest.raises(PathNotAllowed):
        safe_output_path(tmp_path / "exports", name)


def test_safe_output_names(tmp_path):
    base = tmp_path / "exports"
    p = safe_output_path(base, "melt/orbit_v2.mp4", suffixes=(".mp4", ".gif"))
    assert p == (base / "melt" / "orbit_v2.mp4").resolve() and p.parent.is_dir()
    with pytest.raises(PathNotAllowed):
        safe_output_path(base, "orbit.exe", suffixes=(".mp4",))
    # a symlink planted inside the exports folder cannot redirect a write
    (base / "out").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(PathNotAllowed):
        safe_output_path(base, "out/x.mp4")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes are POSIX")
def test_pipes_and_devices_are_refused_before_anything_opens_them(tree):
    import threading

    from pvfx_mcp.errors import InvalidArgument, PvfxError
    from pvfx_mcp.workspace.paths import open_regular_file

    root, _ = tree
    fifo = root / "scenes" / "pipe.ply"
    os.mkfifo(fifo)
    roots = AllowedRoots.of([root, "/dev"])
    done, failures = threading.Event(), []

    def refuse():
        try:
            for path in (fifo, "/dev/zero"):
                with pytest.raises(PathNotAllowed, match="named pipe|character device"):
                    roots.check_read(path)
                with pytest.raises(PathNotAllowed, match="named pipe|character device"):
                    open_regular_file(path, 1000, "bundle")
        except BaseException as exc:  # noqa: BLE001 - reported below
            failures.append(exc)
        done.set()

    t = threading.Thread(target=refuse, daemon=True)  # a blocking open would hang here, not the suite
    t.start()
    assert done.wait(10), "opening a pipe blocked"
    assert not failures, failures
    with pytest.raises(InvalidArgument, match="NUL"):
        roots.check_read(str(root / "scenes") + "/x\x00.ply")
    with pytest.raises(PvfxError, match="more than"):
        open_regular_file(root / "scenes" / "plant.ply", 2, "bundle")
    with pytest.raises(PvfxError, match="folder"):
        open_regular_file(root / "scenes", 100, "bundle")
    assert open_regular_file(root / "scenes" / "plant.ply", 100).read() == b"ply"

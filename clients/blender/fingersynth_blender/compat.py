"""Fixes for the Blender this add-on targets (Debian 12's Blender 3.4 on the system Python 3.11)."""
import builtins


def patch_bvh_importer():
    """Blender 3.4's BVH importer opens its file with mode 'rU', which Python 3.11 removed, so
    File → Import → Motion Capture (.bvh) fails on Debian's Blender. Its module gets an open() that
    drops the 'U' (harmless where the mode still exists). Returns False when the importer is absent."""
    try:
        import io_anim_bvh.import_bvh as importer
    except ImportError:
        return False

    def open_without_u(file, mode="r", *args, **kwargs):
        return builtins.open(file, mode.replace("U", ""), *args, **kwargs)

    importer.open = open_without_u
    return True

"""
Writing a recording, or any result, without ever losing or overwriting one (no ROS import).

A recording is written to ``<out>.partial`` (created exclusively, never through a symlink,
held under an exclusive lock while it is written) and put in place only when it is complete:
by a hard link that fails if ``<out>`` appeared meanwhile, or, with ``force``, by a rename
that replaces ``<out>`` itself (a symlink there is replaced, its target is left alone).
"""

import errno
import fcntl
import os
import stat
import tempfile

__all__ = ['check_output', 'check_result', 'finalize', 'open_partial', 'OutputError',
           'partial_in_use', 'partial_path', 'probe_writable', 'write_result', 'write_text']


class OutputError(ValueError):
    """The output cannot be written as asked; the message says why (one line)."""


def partial_path(out):
    """Where ``out`` is written until it is complete."""
    return out + '.partial'


def partial_in_use(part):
    """Tell whether another live process holds the lock on ``part``."""
    try:
        fd = os.open(part, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)


def check_output(out, force=False):
    """Refuse, with one line, an output that would overwrite or collide with a recording."""
    if os.path.isdir(out):
        raise OutputError(f'{out} is a directory')
    part = partial_path(out)
    if os.path.lexists(part):
        if partial_in_use(part):
            raise OutputError(f'another run is writing {out} (its {part} is locked)')
        raise OutputError(f'{part} is left by an interrupted run: recover it (rename it to a '
                          '.mcap file and analyze it) or remove it first')
    if os.path.lexists(out) and not force:
        kind = 'a symlink' if os.path.islink(out) else 'a file'
        raise OutputError(f'{out} already exists ({kind}); choose another name or pass --force '
                          'to replace it')
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        raise OutputError(f'directory {d} does not exist')
    try:
        name_max = os.pathconf(d, 'PC_NAME_MAX')
    except (OSError, ValueError):
        name_max = 255
    longest = len(os.fsencode(os.path.basename(part)))
    if longest > name_max:
        raise OutputError(f'the file name of {out} is too long: {longest} bytes with its '
                          f'{os.path.basename(part)[-8:]!r} while written, {name_max} at most')
    probe_writable(d)


def probe_writable(directory):
    """
    Create and remove a file in ``directory``; OutputError with the reason if it cannot.

    The probe's name is unique (``mkstemp``), so that the threads of one process (a sweep's
    runs) and other processes can probe one directory at the same time.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix='.hybrid-probe-', dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f'cannot write in {directory}: {e.strerror}') from None


def open_partial(out, force=False):
    """Create ``<out>.partial`` exclusively and lock it; returns a binary file object."""
    check_output(out, force)
    part = partial_path(out)
    try:
        fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
    except FileExistsError:
        raise OutputError(f'another run is writing {out} ({part} exists)') from None
    except OSError as e:
        raise OutputError(f'cannot create {part}: {e.strerror}') from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise OutputError(f'another run is writing {out} ({part} is locked)') from None
    return os.fdopen(fd, 'wb')


def finalize(out, force=False):
    """
    Put ``<out>.partial`` in place as ``out``; returns the path where the recording now is.

    Without ``force`` an ``out`` that appeared meanwhile is never replaced: the recording
    stays at the partial path and OutputError says so.
    """
    part = partial_path(out)
    if not os.path.lexists(part):
        raise OutputError(f'{part} is missing: nothing to put in place')
    if force:
        os.replace(part, out)
        return out
    try:
        os.link(part, out, follow_symlinks=False)
    except FileExistsError:
        raise OutputError(f"{out} appeared during the run and was kept; this run's recording "
                          f'is {part}') from None
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV):
            raise
        # a file system without hard links: a rename after a last check
        if os.path.lexists(out):
            raise OutputError(f"{out} appeared during the run and was kept; this run's "
                              f'recording is {part}') from None
        os.rename(part, out)
        return out
    os.unlink(part)
    return out


def check_result(out, force=False):
    """
    Refuse, with one line, a result file (table, JSON, figure, export) that cannot be written.

    An existing ``out`` is kept unless ``force``; one that is not a regular file (a device, a
    FIFO, a directory) is never replaced, ``force`` or not.  A symlink is replaced itself, its
    target left alone.
    """
    if os.path.lexists(out):
        st = os.lstat(out)
        if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
            raise OutputError(f'{out} exists and is not a regular file; it is never replaced')
        if not force:
            kind = 'a symlink' if stat.S_ISLNK(st.st_mode) else 'a file'
            raise OutputError(f'{out} already exists ({kind}); choose another name or pass '
                              '--force to replace it')
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        raise OutputError(f'directory {d} does not exist')


def write_result(out, write, force=False):
    """
    Write a result file whole or not at all: ``write(binary file)`` fills it.

    The bytes go to a new file of a unique name beside ``out`` (created exclusively: never
    through a planted symlink, never over another file), are flushed to disk, and only then
    take ``out``'s place (a hard link that fails if ``out`` appeared meanwhile, or with
    ``force`` a rename).  On any failure, a full disk included, the new file is removed and
    an existing ``out`` is untouched.
    """
    check_result(out, force)
    d = os.path.dirname(os.path.abspath(out))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{os.path.basename(out)[:100]}.', suffix='.part',
                                   dir=d)
    except OSError as e:
        raise OutputError(f'cannot write {out}: {e.strerror or e}') from None
    try:
        with os.fdopen(fd, 'wb') as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        check_result(out, force)                 # what may have appeared meanwhile
        if force:
            os.replace(tmp, out)
        else:
            try:
                os.link(tmp, out, follow_symlinks=False)
            except FileExistsError:
                raise OutputError(f'{out} appeared meanwhile and was kept') from None
            os.unlink(tmp)
    except OSError as e:
        _remove(tmp)
        kept = 'the old file is kept' if os.path.lexists(out) else 'nothing written'
        raise OutputError(f'cannot write {out}: {e.strerror or e}; {kept}') from None
    except BaseException:
        _remove(tmp)
        raise
    return out


def write_text(out, text, force=False):
    """Write ``text`` (UTF-8) as a result file with :func:`write_result`."""
    return write_result(out, lambda fh: fh.write(text.encode('utf-8')), force)


def _remove(path):
    try:
        os.unlink(path)
    except OSError:
        pass

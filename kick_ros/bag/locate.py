"""Find the MCAP file of a bag given its folder or the file itself."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from .errors import BagFormatError, BagNotFoundError

__all__ = ["BagLocation", "locate_bag"]


@dataclass(frozen=True)
class BagLocation:
    """Where a bag's files are.

    Attributes:
        folder: the bag folder (holding ``metadata.yaml``).
        mcap_path: the single MCAP storage file.
        given: the path as the user gave it.
    """

    folder: Path
    mcap_path: Path
    given: Path

    @property
    def metadata_path(self) -> Path:
        """``folder/metadata.yaml`` (may not exist)."""
        return self.folder / "metadata.yaml"


def locate_bag(path: str | os.PathLike[str]) -> BagLocation:
    """Resolve a bag folder (or ``.mcap`` file) to its single MCAP file.

    Raises:
        BagNotFoundError: nothing at ``path``, or a folder without an MCAP file.
        BagFormatError: a file that is not ``.mcap``, or a bag split over several files.
    """
    given = Path(path)
    if not given.exists():
        raise BagNotFoundError(f"{given}: no such bag folder or file")
    if given.is_file():
        if given.suffix != ".mcap":
            raise BagFormatError(f"{given}: not a bag (expected a bag folder or an .mcap file)")
        return BagLocation(folder=given.parent, mcap_path=given, given=given)
    names: list[str] = []
    meta = given / "metadata.yaml"
    if meta.is_file():
        try:
            doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
            names = [str(n) for n in doc["rosbag2_bagfile_information"]["relative_file_paths"]]
        except Exception:
            names = []
    files = [given / Path(n).name for n in names if (given / Path(n).name).is_file()]
    if not files:
        files = sorted(given.glob("*.mcap"))
    if not files:
        raise BagNotFoundError(f"{given}: folder holds no .mcap file (not an MCAP bag)")
    if len(files) > 1:
        raise BagFormatError(f"{given}: bag is split over {len(files)} files; only single-file "
                             "bags are supported")
    return BagLocation(folder=given, mcap_path=files[0], given=given)

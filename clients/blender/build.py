#!/usr/bin/env python3
"""Builds the Blender extension: `python3 clients/blender/build.py [OUT_DIR]` writes
shapeshift-0.1.0.zip (default into clients/blender/dist/), the add-on with the Python
client (clients/python) as the wheel its manifest names. Install it in Blender with
Edit › Preferences › Get Extensions › Install from Disk. Standard library and pip only."""
import pathlib
import subprocess
import sys
import tempfile
import tomllib
import zipfile

HERE = pathlib.Path(__file__).resolve().parent
ADDON = HERE / "shapeshift_blender"


def main():
    out = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "dist"
    out.mkdir(parents=True, exist_ok=True)
    manifest = tomllib.loads((ADDON / "blender_manifest.toml").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                        "--wheel-dir", tmp, str(HERE.parent / "python")], check=True)
        wheels = {f"./wheels/{w.name}": w for w in pathlib.Path(tmp).glob("*.whl")}
        missing = set(manifest["wheels"]) - set(wheels)
        if missing:
            sys.exit(f"the manifest names wheels pip did not build: {sorted(missing)} (built {sorted(wheels)})")
        target = out / f"{manifest['id']}-{manifest['version']}.zip"
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(ADDON.rglob("*")):
                if f.is_file() and "__pycache__" not in f.parts:
                    z.write(f, f.relative_to(ADDON))
            for name, w in wheels.items():
                z.write(w, name[2:])
    print(target)


if __name__ == "__main__":
    main()

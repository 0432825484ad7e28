// Run MicroPython test files under the MicroPython WebAssembly port, in Node.
//
//   node tools/micropython/run.mjs tests/mpy/test_protocol.py [more files...]
//
// Copies src/vttmod/ and src/vttfw/ to /lib (so `import vttmod.x` works; with MPY_LIB_DIR
// set, the packages in that folder instead, e.g. the .mpy files `vtt firmware deploy` makes), the files of
// tests/mpy/stubs/ (stand-ins for `machine`, `espnow`...) to /lib, and each
// test file with its sibling .py files to /tests. Calls every top-level test_*
// function, prints a FAIL line and the traceback for each failure, and closes
// with `mpy: N passed, M failed`. Exits 1 if anything failed or nothing ran.
// A test_* function that is a generator runs one step (up to its next `yield`) per call
// from JavaScript: the WebAssembly port collects garbage only when a call from
// JavaScript returns (ports/webassembly/main.c), so a test that measures the heap
// yields where the collection must happen.
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..", "..");
const heapBytes = Number(process.env.MPY_HEAP_BYTES || 8 * 1024 * 1024);

function copyTree(mp, hostDir, mpDir) {
  if (!fs.existsSync(hostDir)) return;
  mkdirs(mp, mpDir);
  for (const entry of fs.readdirSync(hostDir, { withFileTypes: true })) {
    const hostPath = path.join(hostDir, entry.name);
    if (entry.isDirectory() && entry.name !== "__pycache__") {
      copyTree(mp, hostPath, `${mpDir}/${entry.name}`);
    } else if (entry.isFile() && (entry.name.endsWith(".py") || entry.name.endsWith(".mpy"))) {
      mp.FS.writeFile(`${mpDir}/${entry.name}`, fs.readFileSync(hostPath));
    }
  }
}

function mkdirs(mp, mpDir) {
  let sofar = "";
  for (const part of mpDir.split("/").filter(Boolean)) {
    sofar += `/${part}`;
    if (!mp.FS.analyzePath(sofar).exists) mp.FS.mkdir(sofar);
  }
}

// Runs inside MicroPython: import the test module, call its test_* functions.
const driver = (moduleName) => `
import sys
_mpy_passed = 0
_mpy_failed = 0
_mpy_steps = []
try:
    _mpy_module = __import__(${JSON.stringify(moduleName)})
except BaseException as exc:
    _mpy_module = None
    _mpy_failed += 1
    print("FAIL ${moduleName} (import)")
    sys.print_exception(exc)
if _mpy_module is not None:
    for _mpy_name in sorted(dir(_mpy_module)):
        _mpy_test = getattr(_mpy_module, _mpy_name)
        if not _mpy_name.startswith("test_") or not callable(_mpy_test):
            continue
        try:
            _mpy_result = _mpy_test()
            if type(_mpy_result).__name__ == "generator":
                _mpy_steps.append((_mpy_name, _mpy_result))
            else:
                _mpy_passed += 1
        except BaseException as exc:
            _mpy_failed += 1
            print("FAIL ${moduleName}::" + _mpy_name)
            sys.print_exception(exc)
        _mpy_result = None


def _mpy_step():
    global _mpy_passed, _mpy_failed
    if not _mpy_steps:
        return False
    name, steps = _mpy_steps[0]
    try:
        next(steps)
        return True
    except StopIteration:
        _mpy_passed += 1
    except BaseException as exc:
        _mpy_failed += 1
        print("FAIL ${moduleName}::" + name)
        sys.print_exception(exc)
    _mpy_steps.pop(0)
    return True
`;

async function runFile(testFile) {
  const mp = await loadMicroPython({
    heapsize: heapBytes,
    stdout: (line) => process.stdout.write(line + "\n"),
    stderr: (line) => process.stderr.write(line + "\n"),
  });
  const libDir = process.env.MPY_LIB_DIR || path.join(root, "src");
  copyTree(mp, path.join(libDir, "vttmod"), "/lib/vttmod");
  copyTree(mp, path.join(libDir, "vttfw"), "/lib/vttfw");
  copyTree(mp, path.join(root, "tests", "mpy", "stubs"), "/lib");
  mkdirs(mp, "/tests");
  const testDir = path.dirname(path.resolve(testFile));
  for (const name of fs.readdirSync(testDir)) {
    if (name.endsWith(".py")) mp.FS.writeFile(`/tests/${name}`, fs.readFileSync(path.join(testDir, name)));
  }
  mp.runPython("import sys\nsys.path.insert(0, '/tests')");
  mp.runPython(driver(path.basename(testFile, ".py")));
  const step = mp.globals.get("_mpy_step");
  while (step()) {}
  return { passed: mp.globals.get("_mpy_passed"), failed: mp.globals.get("_mpy_failed") };
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node tools/micropython/run.mjs TEST_FILE.py [...]");
  process.exit(2);
}
let passed = 0;
let failed = 0;
for (const file of files) {
  if (!fs.existsSync(file)) {
    console.log(`FAIL ${file}: no such file`);
    failed += 1;
    continue;
  }
  try {
    const result = await runFile(file);
    passed += result.passed;
    failed += result.failed;
  } catch (error) {  // the interpreter itself failed (out of memory, driver error)
    console.log(`FAIL ${file}: ${error.stack || error}`);
    failed += 1;
  }
}
console.log(`mpy: ${passed} passed, ${failed} failed`);
process.exit(failed > 0 || passed === 0 ? 1 : 0);

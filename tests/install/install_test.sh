#!/usr/bin/env bash
# The installed library from a user's side: `cmake --install` of the build tree into a temporary
# prefix; the tool in PREFIX/bin finding the installed model; examples/c built with the README's pkg-config lines (shared and static) and
# examples/cmake with find_package, each program run on the shipped model; and what the library
# links and exports: no libzip, libpng or viewer, the C API's functions only.
#   install_test.sh BUILD_DIR SOURCE_DIR LIBDIR [CMAKE_GENERATOR]
# Anything missing fails the test (nothing is skipped).
set -euo pipefail
build=$(cd "$1" && pwd)
src=$(cd "$2" && pwd)
libdir_rel=$3
generator=${4:-Ninja}
model=$src/models/avatarposer.safetensors
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
libdir=$prefix/$libdir_rel
fail() { echo "install_test: FAIL: $*" >&2; exit 1; }
step() { echo "install_test: $*"; }

for tool in cc pkg-config cmake nm readelf ldd; do
  command -v "$tool" >/dev/null || fail "$tool not found"
done
[ -f "$model" ] || fail "$model missing"

step "cmake --install $build --prefix $prefix"
cmake --install "$build" --prefix "$prefix" >"$work/install.log" || { cat "$work/install.log"; fail "cmake --install"; }
for f in include/avatarposer/avatarposer.h "$libdir_rel"/libavatarposer.a \
  "$libdir_rel"/libavatarposer.so "$libdir_rel"/libavatarposer.so.0 \
  "$libdir_rel"/libavatarposer.so.0.1.0 "$libdir_rel"/pkgconfig/avatarposer.pc \
  "$libdir_rel"/pkgconfig/avatarposer-static.pc \
  "$libdir_rel"/cmake/avatarposer/avatarposerConfig.cmake \
  "$libdir_rel"/cmake/avatarposer/avatarposerConfigVersion.cmake \
  "$libdir_rel"/cmake/avatarposer/avatarposerTargets.cmake; do
  [ -e "$prefix/$f" ] || fail "not installed: $f"
done
# The tool: in PREFIX/bin, its default model the installed one.
installed_model=$prefix/share/avatarposer/models/avatarposer.safetensors
for f in bin/avatarposer share/avatarposer/models/avatarposer.safetensors \
  share/avatarposer/configs/calibration.json; do
  [ -e "$prefix/$f" ] || fail "not installed: $f"
done
"$prefix/bin/avatarposer" --version >/dev/null || fail "the installed avatarposer does not run"
run_help=$(cd "$work" && "$prefix/bin/avatarposer" run --help)
grep -qF -- "--model TEXT=$installed_model" <<<"$run_help" ||
  fail "the installed avatarposer's default model is not $installed_model"
step "bin/avatarposer runs; its default model is the installed one"
headers=$(cd "$prefix/include" && find . -type f | sort)
[ "$headers" = "./avatarposer/avatarposer.h" ] || fail "installed headers: $headers (only the C header)"

# The link lines and the libraries: the runtime and the small core only.
export PKG_CONFIG_PATH=$libdir/pkgconfig
for pc in "--libs avatarposer" "--libs --static avatarposer" "--libs avatarposer-static" \
  "--libs --static avatarposer-static"; do
  line=$(pkg-config $pc) || fail "pkg-config $pc"
  step "pkg-config $pc: $line"
  if grep -Eq -- '-l(zip|png|z|lo)\b|viewer' <<<"$line"; then fail "pkg-config $pc: $line"; fi
done
[ "$(pkg-config --modversion avatarposer)" = 0.1.0 ] || fail "avatarposer.pc's version"
# (Outputs are read whole before grep -q: with pipefail, a pipe into grep -q can fail.)
dynamic=$(readelf -d "$libdir/libavatarposer.so")
grep -q 'SONAME.*\[libavatarposer\.so\.0\]' <<<"$dynamic" ||
  fail "libavatarposer.so: no SONAME libavatarposer.so.0"
needed=$(sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' <<<"$dynamic" | tr '\n' ' ')
step "libavatarposer.so needs: $needed"
if grep -Eq 'libzip|libpng|libz\.|liblo' <<<"$needed"; then fail "libavatarposer.so needs $needed"; fi
deps=$(ldd "$libdir/libavatarposer.so")
if grep -Eq 'libzip|libpng|liblo|not found' <<<"$deps"; then
  echo "$deps"
  fail "libavatarposer.so's dependencies"
fi
api=$(sed -nE 's/^AP_API .*[ *](ap_[a-z0-9_]+)\(.*/\1/p' "$prefix/include/avatarposer/avatarposer.h" | sort)
exported=$(nm -D --defined-only "$libdir/libavatarposer.so" | awk '{print $3}' | sort)
[ -n "$api" ] || fail "no AP_API functions found in the header"
if [ "$api" != "$exported" ]; then
  diff <(echo "$api") <(echo "$exported") || true
  fail "libavatarposer.so exports other symbols than the header's AP_API functions (< header, > .so)"
fi
step "libavatarposer.so exports the $(wc -l <<<"$api") AP_API functions only"
undefined=$(nm -u "$libdir/libavatarposer.a" 2>/dev/null | awk '{print $2}' | sort -u)
if grep -Eq '^(zip_|png_|lo_)' <<<"$undefined"; then fail "libavatarposer.a needs libzip/libpng/liblo"; fi
if grep -q kTemplateChunks <<<"$(nm "$libdir/libavatarposer.a" 2>/dev/null)"; then
  fail "libavatarposer.a holds the viewer template"
fi

# examples/c: plain C99, then the README's lines exactly.
cd "$work"
cp "$src/examples/c/main.c" main.c
cc -std=c99 -pedantic -Wall -Wextra -Werror -fsyntax-only main.c $(pkg-config --cflags avatarposer) ||
  fail "examples/c/main.c is not warning-free C99"
step 'cc -std=c99 main.c $(pkg-config --cflags --libs avatarposer) -o example'
cc -std=c99 main.c $(pkg-config --cflags --libs avatarposer) -o example || fail "shared link line"
step 'cc -std=c99 main.c $(pkg-config --cflags --libs avatarposer-static) -o example-static'
cc -std=c99 main.c $(pkg-config --cflags --libs avatarposer-static) -o example-static ||
  fail "static link line"
grep -q 'NEEDED.*libavatarposer\.so\.0' <<<"$(readelf -d example)" ||
  fail "example does not use libavatarposer.so.0"
if grep -q libavatarposer <<<"$(readelf -d example-static)"; then
  fail "example-static needs a shared libavatarposer"
fi
grep -q "libavatarposer.so.0 => $libdir/" <<<"$(LD_LIBRARY_PATH=$libdir ldd ./example)" ||
  fail "example does not load the installed libavatarposer.so.0"
LD_LIBRARY_PATH=$libdir ./example "$model" || fail "example (shared) failed"
env -u LD_LIBRARY_PATH ./example-static "$model" || fail "example-static failed"

# examples/cmake: find_package(avatarposer) from the prefix, in a fresh build folder.
step "examples/cmake with CMAKE_PREFIX_PATH=$prefix"
cmake -S "$src/examples/cmake" -B "$work/cmake-build" -G "$generator" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >"$work/cmake.log" 2>&1 || { cat "$work/cmake.log"; fail "configure examples/cmake"; }
grep -q "^avatarposer_DIR:PATH=$libdir/cmake/avatarposer$" "$work/cmake-build/CMakeCache.txt" ||
  fail "examples/cmake did not find the installed package"
cmake --build "$work/cmake-build" >"$work/cmake-build.log" 2>&1 || { cat "$work/cmake-build.log"; fail "build examples/cmake"; }
env -u LD_LIBRARY_PATH "$work/cmake-build/avatarposer-example" "$model" || fail "examples/cmake: avatarposer-example"
env -u LD_LIBRARY_PATH "$work/cmake-build/avatarposer-example-c-static" "$model" >/dev/null ||
  fail "examples/cmake: avatarposer-example-c-static"
step "all installed-tree checks passed"

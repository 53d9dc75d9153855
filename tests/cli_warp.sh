#!/usr/bin/env bash
# `cagebind warp`: a generated chessboard under a bent cage with each
# method (Green keeps the squares' right angles best), the identity, the
# cage formats, --y-up, --keep-outside, JPEG out, and precise errors for bad
# cages, images and flags. Prints TAP lines.
set -u
BUILD=${1:?usage: cli_warp.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"
SRC=$(cd "$(dirname "$0")/.." && pwd)

/usr/bin/python3 "$SRC/scripts/chessboard.py" "$T" --size 128 --squares 8
check "the chessboard and its cages are generated" test -s "$T/chess.png" -a -s "$T/bend.txt"

# png_info FILE: "WIDTH HEIGHT DEPTH COLOURTYPE" from the IHDR chunk.
png_info() {
    /usr/bin/python3 -c 'import struct,sys; d=open(sys.argv[1],"rb").read(); print(*struct.unpack(">IIBB", d[16:26]))' "$1"
}
# json_get FILE EXPR: a value of the JSON report.
json_get() { /usr/bin/python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$1" "$2"; }

for m in mvc green harmonic; do
    "$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/$m.png" --method "$m" --json >"$T/$m.json" 2>"$T/err"
    check "warp --method $m succeeds" test $? -eq 0 -a -s "$T/$m.png"
    check "warp --method $m writes an RGBA PNG of the input's size" test "$(png_info "$T/$m.png")" = "128 128 8 6"
    check "warp --method $m reports its method and measures" \
        test "$(json_get "$T/$m.json" 'd["method"] + " " + str(d["measures"]["cells"] > 100)')" = "$m True"
done
g=$(json_get "$T/green.json" 'd["measures"]["angle_deviation_mean_deg"]')
mv=$(json_get "$T/mvc.json" 'd["measures"]["angle_deviation_mean_deg"]')
h=$(json_get "$T/harmonic.json" 'd["measures"]["angle_deviation_mean_deg"]')
echo "# mean angle deviation from 90 deg: mvc $mv, green $g, harmonic $h"
check "Green keeps the bent squares closer to right angles than MVC and harmonic" \
    /usr/bin/python3 -c "import sys; sys.exit(not ($g < $mv and $g < $h))"

"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/cage.txt" -o "$T/id.png" --json >"$T/id.json"
check "the identity warp keeps every cell's area and right angles" \
    test "$(json_get "$T/id.json" 'abs(d["measures"]["area_ratio_mean"] - 1) < 1e-9 and d["measures"]["angle_deviation_max_deg"] < 1e-6')" = True

"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/keep.png" --keep-outside --grid 8 -q >"$T/out"
check "--keep-outside keeps the input's channels (RGB) and -q prints nothing" \
    test "$(png_info "$T/keep.png")" = "128 128 8 2" -a ! -s "$T/out"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/back.png" --backward -q
check "--backward writes an image" test "$(png_info "$T/back.png")" = "128 128 8 6"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/out.jpg" --keep-outside -q
check "a .jpg output is a JPEG" test "$(head -c 3 "$T/out.jpg" | od -An -tx1 | tr -d ' ')" = ffd8ff
"$CB" warp "$T/out.jpg" "$T/cage.txt" "$T/cage.txt" -o "$T/from_jpeg.png" -q
check "a JPEG input warps" test "$(png_info "$T/from_jpeg.png")" = "128 128 8 6"

# The same cage as JSON, SVG path (relative moves) and y-up text.
awk 'NR > 1 {printf "%s[%s, %s]", (NR > 2 ? ", " : "{\"vertices\": ["), $1, $2} END {print "]}"}' "$T/cage.txt" >"$T/cage.json"
awk 'NR > 1 {printf "%s %s %s", (NR == 2 ? "M" : " L"), $1, $2} END {print " Z"}' "$T/cage.txt" |
    sed 's/^/<svg xmlns="http:\/\/www.w3.org\/2000\/svg">\n<path d="/; s/$/"\/>\n<\/svg>/' >"$T/cage.svg"
awk 'NR == 1 {print; next} {printf "%s %.17g\n", $1, 128 - $2}' "$T/cage.txt" >"$T/cage_up.txt"
awk 'NR == 1 {print; next} {printf "%s %.17g\n", $1, 128 - $2}' "$T/bend.txt" >"$T/bend_up.txt"
"$CB" warp "$T/chess.png" "$T/cage.json" "$T/bend.txt" -o "$T/j.png" -q &&
    check "a JSON cage gives the same image as the text cage" cmp -s "$T/j.png" "$T/mvc.png"
"$CB" warp "$T/chess.png" "$T/cage.svg" "$T/bend.txt" -o "$T/s.png" -q &&
    check "an SVG cage gives the same image as the text cage" cmp -s "$T/s.png" "$T/mvc.png"
"$CB" warp "$T/chess.png" "$T/cage_up.txt" "$T/bend_up.txt" --y-up -o "$T/u.png" -q
check "--y-up cages drawn y-up give the same image" cmp -s "$T/u.png" "$T/mvc.png"

# errors
printf '4\n0 0\n100 100\n100 0\n0 x\n' >"$T/bad.txt"
"$CB" warp "$T/chess.png" "$T/bad.txt" "$T/bend.txt" -o "$T/x.png" 2>"$T/err"
check "a bad cage line is an error with file and line (exit 2)" \
    test $? -eq 2 -a -n "$(grep -F "bad.txt:5:" "$T/err")"
printf '4\n10 10\n100 100\n100 10\n10 100\n' >"$T/bowtie.txt"
"$CB" warp "$T/chess.png" "$T/bowtie.txt" "$T/bowtie.txt" -o "$T/x.png" 2>"$T/err"
check "a self-intersecting cage is refused with the reason" \
    test $? -eq 2 -a -n "$(grep -F "bowtie.txt: 2D cage refused: not simple" "$T/err")"
printf '3\n10 10\n100 10\n50 90\n' >"$T/tri.txt"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/tri.txt" -o "$T/x.png" 2>"$T/err"
check "a deformed cage with another vertex count is refused" \
    test $? -eq 2 -a -n "$(grep -F "has 3 vertices" "$T/err")"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/x.png" --max-pixels 1000 2>"$T/err"
check "--max-pixels refuses a larger image from its header" \
    test $? -eq 2 -a -n "$(grep -F "128 x 128 pixels is above the limit of 1000" "$T/err")"
head -c 60 "$T/chess.png" >"$T/trunc.png"
"$CB" warp "$T/trunc.png" "$T/cage.txt" "$T/bend.txt" -o "$T/x.png" 2>"$T/err"
check "a truncated PNG is an error naming the file" test $? -eq 2 -a -n "$(grep -F "trunc.png" "$T/err")"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/x.png" --method bogus 2>"$T/err"
check "an unknown method is a usage error" test $? -eq 2 -a -n "$(grep -F "bogus" "$T/err")"
"$CB" warp "$T/chess.png" "$T/cage.txt" "$T/bend.txt" -o "$T/x.png" --grid 0 2>"$T/err"
check "--grid 0 is a usage error" test $? -eq 2
"$CB" warp "$T/chess.png" "$T/cage.txt" -o "$T/x.png" 2>"$T/err"
check "a missing deformed cage is a usage error" test $? -eq 2
test "$failed" -eq 0

#!/usr/bin/env bash
# The man pages (docs/man, built into BUILD/man) against the help texts they
# document: both render with man -l without a warning, and every command,
# option, method, choice and environment variable of "cagebind --help",
# "cagebind help COMMAND" and "cagebindd --help" appears in its page, so that
# neither can change without the other. Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_man.sh BUILD_DIR}
here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
if ! command -v man >/dev/null || ! command -v groff >/dev/null; then
    if [ "${CI:-}" = true ]; then fail "man and groff are installed (scripts/deps.sh --test)"; exit 1; fi
    echo "# skip: no man or groff (scripts/deps.sh --test installs them)"
    exit 0
fi

# words TEXT_FILE: the tokens a page must name, one a line.
words() {
    {
        # options: -o, --tol-rel (not the "-intersections" of a word)
        grep -oE '(^|[^A-Za-z0-9_-])--?[a-z][a-z0-9-]*' "$1" | sed 's/^[^-]*//'
        # commands (two spaces in) and methods (eight) of cagebind's list
        sed -n 's/^  \([a-z][a-z]*\)\( .*\)*$/\1/p; s/^        \([a-z][a-z]*\)  .*/\1/p' "$1"
        # choices: "a|b|c", "a | b", "one of a, b, c, default d"
        grep -oE '[a-z][a-z0-9]*( ?\| ?[a-z][a-z0-9]*)+' "$1" | tr -d ' ' | tr '|' '\n'
        grep -oE 'one of [a-z0-9, ]+' "$1" | sed 's/^one of //; s/, default.*//' | tr -d ' ' | tr ',' '\n'
        grep -oE '\b[A-Z][A-Z0-9]*_[A-Z0-9_]+\b' "$1"
    } | grep -v '^$' | sort -u
}

# check_page PAGE HELP_FILE: renders PAGE, then looks for every word of HELP_FILE.
check_page() {
    local page=$1 help=$2 name
    name=$(basename "$page")
    if [ ! -s "$page" ]; then fail "$name is built"; return; fi
    LC_ALL=C.UTF-8 MANWIDTH=80 man --warnings=all -l "$page" >/dev/null 2>"$T/warn"
    check "man -l renders $name" test $? -eq 0
    check_diag() { head -n 3 "$T/warn" | tr '\n' ' '; }
    check "$name renders without a warning (groff -ww)" test ! -s "$T/warn"
    groff -ww -z -man "$page" 2>"$T/warn"
    check "$name passes groff -ww -z -man" test ! -s "$T/warn"
    check_diag() { :; }
    # Wide lines: no word is hyphenated or split.
    LC_ALL=C MANWIDTH=1000 man -l "$page" 2>/dev/null | col -b >"$T/page.txt"
    words "$help" >"$T/words"
    check "$(basename "$help") names options and commands ($(wc -l <"$T/words"))" \
        test "$(wc -l <"$T/words")" -ge 20
    local missing=()
    while read -r w; do
        grep -qE -- "(^|[^A-Za-z0-9_-])$w([^A-Za-z0-9_-]|$)" "$T/page.txt" || missing+=("$w")
    done <"$T/words"
    check_diag() { echo "missing: ${missing[*]}"; }
    check "every word of $(basename "$help") is in $name" test "${#missing[@]}" -eq 0
    check_diag() { :; }
}

"$BUILD/cagebind" --help >"$T/cagebind.help"
for c in $(sed -n 's/^  \([a-z][a-z]*\)\( .*\)*$/\1/p' "$T/cagebind.help" | sort -u); do
    "$BUILD/cagebind" help "$c" >>"$T/cagebind.help"
done
"$BUILD/cagebindd" --help >"$T/cagebindd.help"
check_page "$BUILD/man/cagebind.1" "$T/cagebind.help"
check_page "$BUILD/man/cagebindd.8" "$T/cagebindd.help"

# The check itself: a flag the page lacks is found.
printf '  --no-such-flag-anywhere   x\n' >"$T/extra.help"
words "$T/extra.help" >"$T/words"
check "the word list finds a new flag" grep -qx -- '--no-such-flag-anywhere' "$T/words"
check "a new flag is not in the page" \
    test -z "$(grep -- '--no-such-flag-anywhere' "$T/page.txt")"
[ "$failed" -eq 0 ]

#!/usr/bin/env bash
# fuzz/seed.sh: (re)writes the seed inputs of the fuzz targets that read
# project files, from files committed elsewhere in the repository, so that a
# seed is never edited by hand. Seeds are named `seed-*`; what the fuzzer
# adds (`found-*`) is left alone. Run it after a fixture's format changes,
# then commit fuzz/corpus/.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
corpus="$repo/fuzz/corpus"
cd "$repo"

seed() { # seed TARGET NAME: stdin becomes corpus/TARGET/seed-NAME
    mkdir -p "$corpus/$1"
    cat > "$corpus/$1/seed-$2"
}

# annotation: the hand-written annotation files of lfd-feedback's tests.
for f in crates/lfd-feedback/tests/data/annotations/*.toml; do
    seed annotation "$(basename "$f")" < "$f"
done

# operator_set: the shipped operator-set files.
for f in crates/lfd-feedback/operators/*.toml; do
    seed operator_set "$(basename "$f")" < "$f"
done

# track_file: the shipped track files.
for f in tracks/*.toml; do
    seed track_file "$(basename "$f")" < "$f"
done

# bundle: the fixture bundles without their trailing 32-byte SHA-256 (the
# target appends the checksum of what it is given).
for f in fixtures/bundles/*.lfdb; do
    size=$(wc -c < "$f")
    head -c "$((size - 32))" "$f" | seed bundle "$(basename "$f" .lfdb)"
done

# review_request: requests to the server lfd_review::fuzzing::request
# assumes (127.0.0.1:4000), as the review page sends them (lfd-review's
# routes): a page load, the review read, a check and a save.
crlf() { sed 's/$/\r/'; }
crlf <<'REQ' | seed review_request get-page
GET / HTTP/1.1
Host: 127.0.0.1:4000
Accept: text/html

REQ
crlf <<'REQ' | seed review_request get-api-localhost
GET /api/review HTTP/1.1
Host: localhost:4000
Connection: close

REQ
body='{"items":[{"steps":[0,9],"critique":true}]}'
{ crlf <<REQ
POST /api/check HTTP/1.1
Host: 127.0.0.1:4000
Origin: http://127.0.0.1:4000
Content-Type: application/json
Content-Length: ${#body}

REQ
  printf '%s' "$body"; } | seed review_request post-check
{ crlf <<REQ
POST /api/save HTTP/1.1
Host: 127.0.0.1:4000
Content-Type: application/json
Content-Length: ${#body}

REQ
  printf '%s' "$body"; } | seed review_request post-save

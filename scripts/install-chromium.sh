#!/usr/bin/env bash
# Chromium for the web app's browser tests (Playwright drives the system browser; its own
# browser download does not work on machines without internet). Idempotent and quick when
# Chromium is there; never fails the build: without it the browser tests skip and say why.
for candidate in "${SGDN_CHROMIUM:-}" chromium chromium-browser; do
    if [ -n "$candidate" ] && command -v "$candidate" >/dev/null 2>&1; then
        exit 0
    fi
done
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "no Chromium, and no apt-get as root to install it: the browser tests will be skipped"
    exit 0
fi
echo "installing Chromium from the system packages for the browser tests (apt-get install chromium)"
options=(-y -q -o Acquire::Retries=1 -o Acquire::http::Timeout=30 -o Dpkg::Use-Pty=0)
export DEBIAN_FRONTEND=noninteractive
if ! timeout 900 apt-get install "${options[@]}" chromium >/tmp/sgdn-chromium-install.log 2>&1; then
    timeout 300 apt-get update -q >>/tmp/sgdn-chromium-install.log 2>&1
    timeout 900 apt-get install "${options[@]}" chromium >>/tmp/sgdn-chromium-install.log 2>&1 \
        || echo "could not install Chromium (see /tmp/sgdn-chromium-install.log): the browser tests will be skipped"
fi
exit 0

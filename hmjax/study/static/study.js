// The rating page of `hmjax study serve`: no condition is named anywhere in it; the
// server sends opaque video ids in the placement it chose for this rater.
"use strict";

const $ = (id) => document.getElementById(id);
let assignment = null;
let current = null;

async function api(path, body) {
  const response = await fetch(path, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  let data = {};
  try {
    data = await response.json();
  } catch (err) {
    data = {};
  }
  if (!response.ok) {
    throw new Error(data.error || `the server answered ${response.status}`);
  }
  return data;
}

function showMessage(text, kind) {
  const m = $("message");
  m.textContent = text;
  m.className = kind || "error";
}

async function start() {
  showMessage("", "ok");
  try {
    assignment = await api("/api/start", { rater: $("rater").value.trim() });
  } catch (err) {
    showMessage(err.message);
    return;
  }
  $("rater").value = assignment.rater;
  $("rater").readOnly = true;
  $("start").disabled = true;
  nextSegment();
}

function nextSegment() {
  current = assignment.segments.find((s) => !s.done) || null;
  if (current === null) {
    $("segment").hidden = true;
    $("done").hidden = false;
    return;
  }
  renderSegment(current);
}

function allPlayed() {
  return current.videos.every((v) => v.played);
}

function ratingsChosen() {
  const out = {};
  for (const v of current.videos) {
    const checked = document.querySelector(`input[name="rate-${v.video}"]:checked`);
    if (checked) out[v.video] = Number(checked.value);
  }
  return out;
}

function refresh() {
  const open = allPlayed();
  for (const fs of document.querySelectorAll("fieldset.rating")) fs.disabled = !open;
  $("hint").hidden = open;
  $("submit").disabled = !open || Object.keys(ratingsChosen()).length !== current.videos.length;
}

async function reportPlayed(entry, label) {
  try {
    await api("/api/played", {
      rater: assignment.rater, segment: current.segment, video: entry.video,
    });
  } catch (err) {
    showMessage(err.message);
    return;
  }
  entry.played = true;
  label.textContent = "played to the end";
  label.classList.add("played");
  refresh();
}

function renderSegment(seg) {
  $("intro").hidden = true;
  $("segment").hidden = false;
  const done = assignment.segments.filter((s) => s.done).length;
  $("progress").textContent =
    `Rater ${assignment.rater}: segment ${done + 1} of ${assignment.segments.length}`;
  const box = $("videos");
  box.replaceChildren();
  for (const v of seg.videos) {
    const card = document.createElement("div");
    card.className = "card";
    const title = document.createElement("h2");
    title.textContent = `Video ${v.position}`;
    const video = document.createElement("video");
    video.src = v.url;
    video.controls = true;
    video.preload = "auto";
    video.playsInline = true;
    video.dataset.video = v.video;
    const state = document.createElement("p");
    state.className = "state" + (v.played ? " played" : "");
    state.textContent = v.played ? "played to the end" : "not played to the end yet";
    // No skipping ahead: playback may only move past what has been watched.
    let watched = 0;
    video.addEventListener("timeupdate", () => {
      if (!video.seeking) watched = Math.max(watched, video.currentTime);
    });
    video.addEventListener("seeking", () => {
      if (video.currentTime > watched + 0.5) video.currentTime = watched;
    });
    // Normal speed only: a faster clip shows faster motion than the one being judged.
    video.setAttribute("controlsList", "noplaybackrate nodownload");
    video.disablePictureInPicture = true;
    video.addEventListener("ratechange", () => {
      if (video.playbackRate !== 1) video.playbackRate = 1;
    });
    video.addEventListener("ended", () => {
      if (!v.played) reportPlayed(v, state);
    });
    const fs = document.createElement("fieldset");
    fs.className = "rating";
    fs.disabled = true;
    const legend = document.createElement("legend");
    legend.textContent = assignment.question;
    fs.append(legend);
    for (const option of assignment.scale) {
      const label = document.createElement("label");
      const input = document.createElement("input");
      input.type = "radio";
      input.name = `rate-${v.video}`;
      input.value = String(option.value);
      input.addEventListener("change", refresh);
      label.append(input, ` ${option.value} – ${option.label}`);
      fs.append(label);
    }
    card.append(title, video, state, fs);
    box.append(card);
  }
  refresh();
}

async function submit() {
  $("submit").disabled = true;
  try {
    await api("/api/rate", {
      rater: assignment.rater, segment: current.segment, ratings: ratingsChosen(),
    });
  } catch (err) {
    showMessage(err.message);
    refresh();
    return;
  }
  current.done = true;
  showMessage("Saved. Thank you.", "ok");
  nextSegment();
}

$("start").addEventListener("click", start);
$("submit").addEventListener("click", submit);
$("rater").addEventListener("keydown", (e) => {
  if (e.key === "Enter") start();
});

// Colour maps of the page: viridis for ERS and std (a polynomial fit, within 0.01 of
// matplotlib's table), and blue-white-red for differences.

const C = [
  [0.2777273272234177, 0.005407344544966578, 0.3340998053353061],
  [0.1050930431085774, 1.404613529898575, 1.384590162594685],
  [-0.3308618287255563, 0.214847559468213, 0.09509516302823659],
  [-4.634230498983486, -5.799100973351585, -19.33244095627987],
  [6.228269936347081, 14.17993336680509, 56.69055260068105],
  [4.776384997670288, -13.74514537774601, -65.35303263337234],
  [-5.435455855934631, 4.645852612178535, 26.3124352495832],
];

function viridisRgb(t) {
  const out = [0, 0, 0];
  for (let c = 0; c < 3; c++) {
    let v = C[6][c];
    for (let k = 5; k >= 0; k--) v = C[k][c] + t * v;
    out[c] = Math.round(Math.min(1, Math.max(0, v)) * 255);
  }
  return out;
}

export const VIRIDIS = Array.from({ length: 256 }, (_, i) => viridisRgb(i / 255));

export function viridis(t) {
  const i = Math.round(Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * 255);
  return VIRIDIS[i];
}

// d in [-1, 1]: blue (below) through white to red (above)
export function diverging(d) {
  const t = Math.min(1, Math.max(-1, Number.isFinite(d) ? d : 0));
  if (t < 0) {
    const a = -t;
    return [Math.round(255 * (1 - a) + 33 * a), Math.round(255 * (1 - a) + 102 * a), Math.round(255 * (1 - a) + 172 * a)];
  }
  return [Math.round(255 * (1 - t) + 178 * t), Math.round(255 * (1 - t) + 24 * t), Math.round(255 * (1 - t) + 43 * t)];
}

// An offscreen canvas of nx x ny pixels, row 0 at the top = the largest y.
export function gridImage(values, colour) {
  const ny = values.length;
  const nx = ny ? values[0].length : 0;
  const cv = document.createElement("canvas");
  cv.width = Math.max(1, nx);
  cv.height = Math.max(1, ny);
  const ctx = cv.getContext("2d");
  const img = ctx.createImageData(cv.width, cv.height);
  for (let j = 0; j < ny; j++) {
    const row = values[j];
    const py = ny - 1 - j;
    for (let i = 0; i < nx; i++) {
      const [r, g, b] = colour(row[i]);
      const o = (py * nx + i) * 4;
      img.data[o] = r;
      img.data[o + 1] = g;
      img.data[o + 2] = b;
      img.data[o + 3] = 255;
    }
  }
  ctx.putImageData(img, 0, 0);
  return cv;
}

export function drawLegend(canvas, colour) {
  const ctx = canvas.getContext("2d");
  for (let x = 0; x < canvas.width; x++) {
    const [r, g, b] = colour(x / (canvas.width - 1));
    ctx.fillStyle = `rgb(${r},${g},${b})`;
    ctx.fillRect(x, 0, 1, canvas.height);
  }
}

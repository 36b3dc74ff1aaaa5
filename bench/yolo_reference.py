"""Independent reference for CodeGraph's YOLO-seg decode: onnxruntime + numpy, written after
ultralytics' LetterBox, non_max_suppression and process_mask (upsample the prototype masks to the
input, crop to the box, > 0.5, then remove the padding and resize to the image).

usage: yolo_reference.py MODEL RAW_RGB WIDTH HEIGHT INPUT_W INPUT_H LAYOUT(v5|v8) NUM_CLASSES CONF IOU
prints JSON: [{class, score, box: [x0, y0, x1, y1] (image px), mask: base64 packbits row-major}]
"""
import base64
import json
import sys

import numpy as np
import onnxruntime as ort


def resize_bilinear(img, out_h, out_w):
    """cv2.resize INTER_LINEAR / torch bilinear align_corners=False on an HxWxC float array."""
    h, w = img.shape[:2]
    ys = np.clip((np.arange(out_h) + 0.5) * (h / out_h) - 0.5, 0, None)
    xs = np.clip((np.arange(out_w) + 0.5) * (w / out_w) - 0.5, 0, None)
    y0 = np.minimum(np.floor(ys).astype(int), h - 1)
    x0 = np.minimum(np.floor(xs).astype(int), w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    fy = (ys - y0)[:, None, None]
    fx = (xs - x0)[None, :, None]
    top = img[y0][:, x0] * (1 - fx) + img[y0][:, x1] * fx
    bottom = img[y1][:, x0] * (1 - fx) + img[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy


def letterbox(rgb, new_w, new_h):
    h, w = rgb.shape[:2]
    r = min(new_h / h, new_w / w)
    unpad_w, unpad_h = int(round(w * r)), int(round(h * r))
    dw, dh = (new_w - unpad_w) / 2, (new_h - unpad_h) / 2
    img = rgb.astype(np.float64)
    if (unpad_w, unpad_h) != (w, h):
        img = resize_bilinear(img, unpad_h, unpad_w)
    top, left = int(round(dh - 0.1)), int(round(dw - 0.1))
    out = np.full((new_h, new_w, 3), 114.0)
    out[top:top + unpad_h, left:left + unpad_w] = img
    return out, r, (left, top), (unpad_w, unpad_h)


def nms(boxes, scores, iou_thres):
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        xx0 = np.maximum(boxes[i, 0], boxes[order[1:], 0])
        yy0 = np.maximum(boxes[i, 1], boxes[order[1:], 1])
        xx1 = np.minimum(boxes[i, 2], boxes[order[1:], 2])
        yy1 = np.minimum(boxes[i, 3], boxes[order[1:], 3])
        inter = np.clip(xx1 - xx0, 0, None) * np.clip(yy1 - yy0, 0, None)
        area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
        iou = inter / (area(boxes[i]) + area(boxes[order[1:]]) - inter)
        order = order[1:][iou <= iou_thres]
    return np.array(keep, dtype=int)


def main():
    model, raw, w, h, iw, ih, layout, nc, conf, iou = sys.argv[1:]
    w, h, iw, ih, nc, conf, iou = int(w), int(h), int(iw), int(ih), int(nc), float(conf), float(iou)
    rgb = np.frombuffer(open(raw, "rb").read(), dtype=np.uint8).reshape(h, w, 3)
    img, r, (left, top), (unpad_w, unpad_h) = letterbox(rgb, iw, ih)
    x = (img / 255.0).transpose(2, 0, 1)[None].astype(np.float32)
    sess = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
    out0, protos = sess.run(None, {sess.get_inputs()[0].name: x})
    pred = out0[0] if layout == "v5" else out0[0].T  # rows of anchors
    k = protos.shape[1]
    if layout == "v5":
        obj = pred[:, 4]
        cls = pred[:, 5:5 + nc] * obj[:, None]
        coeffs = pred[:, 5 + nc:5 + nc + k]
        pred_ok = obj > conf
    else:
        cls = pred[:, 4:4 + nc]
        coeffs = pred[:, 4 + nc:4 + nc + k]
        pred_ok = np.ones(len(pred), dtype=bool)
    best = cls.argmax(1)
    score = cls[np.arange(len(cls)), best]
    ok = pred_ok & (score > conf) & (pred[:, 2] > 0) & (pred[:, 3] > 0)
    xywh, best, score, coeffs = pred[ok, :4], best[ok], score[ok], coeffs[ok]
    boxes = np.stack([xywh[:, 0] - xywh[:, 2] / 2, xywh[:, 1] - xywh[:, 3] / 2,
                      xywh[:, 0] + xywh[:, 2] / 2, xywh[:, 1] + xywh[:, 3] / 2], 1)
    keep = nms(boxes + best[:, None] * 7680.0, score, iou)[:100]
    boxes, best, score, coeffs = boxes[keep], best[keep], score[keep], coeffs[keep]
    c, mh, mw = protos.shape[1:]
    results = []
    for b, cl, s, co in zip(boxes, best, score, coeffs):
        m = 1 / (1 + np.exp(-(co @ protos[0].reshape(c, -1)))).reshape(mh, mw)
        m = resize_bilinear(m[:, :, None].astype(np.float64), ih, iw)[:, :, 0]
        rr = np.arange(iw)[None, :]
        cc = np.arange(ih)[:, None]
        m = m * ((rr >= b[0]) & (rr < b[2]) & (cc >= b[1]) & (cc < b[3]))
        m = m[top:top + unpad_h, left:left + unpad_w]
        m = resize_bilinear(m[:, :, None], h, w)[:, :, 0] > 0.5
        if not m.any():
            continue  # a detection without mask pixels is no instance (CodeGraph drops it too)
        bi = [(b[0] - left) / r, (b[1] - top) / r, (b[2] - left) / r, (b[3] - top) / r]
        bi = [float(np.clip(v, 0, lim)) for v, lim in zip(bi, [w, h, w, h])]
        results.append({"class": int(cl), "score": float(s), "box": bi,
                        "mask": base64.b64encode(np.packbits(m.reshape(-1)).tobytes()).decode()})
    print(json.dumps(results))


if __name__ == "__main__":
    main()
